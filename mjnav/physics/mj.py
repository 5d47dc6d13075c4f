"""The one door to MuJoCo and dm_control: the GL backend is chosen before they load.

Every module of mjnav that needs MuJoCo imports it from here
(``from mjnav.physics.mj import mujoco, mjcf``), so ``MUJOCO_GL`` is always fixed
first (see ``mjnav.physics.gl``).
"""

from __future__ import annotations

from mjnav.physics import gl

GL_BACKEND = gl.select()

import mujoco  # noqa: E402
from dm_control import mjcf  # noqa: E402

__all__ = ["GL_BACKEND", "mjcf", "mujoco"]
