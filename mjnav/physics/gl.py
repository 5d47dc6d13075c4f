"""Choosing the OpenGL backend MuJoCo renders with, before MuJoCo is imported.

MuJoCo reads ``MUJOCO_GL`` once, when it is first imported, so the choice is fixed per
process. ``select()`` honours a ``MUJOCO_GL`` that is already set; otherwise it tries
``egl`` then ``osmesa`` (each proven by rendering a frame in a child process, since a
failed GL backend cannot be unloaded from this one) and exports the winner, which
child processes inherit. ``mjnav.physics.mj`` calls it before importing MuJoCo.
"""

from __future__ import annotations

import ctypes.util
import json
import os
import subprocess
import sys
import warnings
from dataclasses import dataclass

from mjnav.world.errors import UserError

#: Headless backends, in the order ``select`` tries them.
CANDIDATES: tuple[str, ...] = ("egl", "osmesa")
_LIBRARIES = {"egl": "EGL", "osmesa": "OSMesa"}

INSTALL_HINT = (
    "no headless OpenGL backend works here: install EGL (Debian/Ubuntu: "
    "`apt-get install -y libegl1 libgl1`) or OSMesa (`apt-get install -y libosmesa6`), "
    "or set MUJOCO_GL to a backend that works (egl, osmesa, glfw); `mjnav doctor` tests each"
)

# Renders frames of a tiny scene; prints one JSON line. Run with MUJOCO_GL set.
_PROBE_SCRIPT = """
import json, sys, time
import mujoco
xml = ('<mujoco><visual><quality shadowsize="0"/></visual><worldbody>'
       '<light pos="0 0 3"/><geom type="plane" size="2 2 .1"/>'
       '<geom type="box" pos="0 0 .2" size=".2 .2 .2" rgba="1 0 0 1"/></worldbody></mujoco>')
model = mujoco.MjModel.from_xml_string(xml)
data = mujoco.MjData(model)
mujoco.mj_forward(model, data)
frames, size = int(sys.argv[1]), int(sys.argv[2])
renderer = mujoco.Renderer(model, size, size)
renderer.update_scene(data)
image = renderer.render()
start = time.perf_counter()
for _ in range(frames):
    renderer.update_scene(data)
    renderer.render()
elapsed = time.perf_counter() - start
renderer.close()
print(json.dumps({"ms_per_frame": 1000 * elapsed / max(frames, 1), "mean": float(image.mean())}))
"""


@dataclass(frozen=True)
class ProbeResult:
    """Whether a GL backend rendered in a child process, and how fast."""

    backend: str
    ok: bool
    ms_per_frame: float | None = None
    error: str | None = None


def probe(backend: str, frames: int = 1, size: int = 64, timeout: float = 120.0) -> ProbeResult:
    """Render ``frames`` (size × size) frames with ``MUJOCO_GL=backend`` in a child process."""
    lib = _LIBRARIES.get(backend)
    if lib is not None and ctypes.util.find_library(lib) is None:
        return ProbeResult(backend, False, error=f"lib{lib} not found")
    env = {k: v for k, v in os.environ.items() if k != "PYOPENGL_PLATFORM"}
    env["MUJOCO_GL"] = backend
    cmd = [sys.executable, "-c", _PROBE_SCRIPT, str(frames), str(size)]
    try:
        done = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    except subprocess.TimeoutExpired:
        return ProbeResult(backend, False, error=f"no frame within {timeout:.0f} s")
    if done.returncode != 0:
        lines = (done.stderr or done.stdout).strip().splitlines()
        return ProbeResult(backend, False, error=lines[-1] if lines else f"exit {done.returncode}")
    result = json.loads(done.stdout.strip().splitlines()[-1])
    if result["mean"] <= 0.0:
        return ProbeResult(backend, False, error="rendered an all-black frame")
    return ProbeResult(backend, True, ms_per_frame=result["ms_per_frame"])


def select() -> str:
    """The GL backend of this process: ``MUJOCO_GL`` if set, else the first that renders.

    Raises:
        UserError: when ``MUJOCO_GL`` is unset and neither EGL nor OSMesa renders,
            with what to install.
    """
    chosen = os.environ.get("MUJOCO_GL", "").strip().lower()
    if chosen:
        return chosen
    if "mujoco" in sys.modules:
        # Too late to choose: MuJoCo picked its default (GLFW) when it was imported.
        warnings.warn(
            "mujoco was imported before mjnav chose MUJOCO_GL; headless rendering may fail. "
            "Set MUJOCO_GL=egl (or osmesa) before importing mujoco.",
            RuntimeWarning,
            stacklevel=2,
        )
        return "glfw"
    failures = []
    for backend in CANDIDATES:
        result = probe(backend)
        if result.ok:
            os.environ["MUJOCO_GL"] = backend
            return backend
        failures.append(f"{backend}: {result.error}")
    raise UserError(f"{INSTALL_HINT} ({'; '.join(failures)})")
