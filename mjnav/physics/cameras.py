"""Offscreen renderers of one world: the robots' egocentric cameras, overview, first person.

Renderers hold a GL context, which belongs to the process that made it: they are
created lazily on first use (so an env can be built, then forked or pickled into a
worker that renders) and re-created if the process changed. ``close()`` frees them
explicitly, so nothing is left for the interpreter's exit to tear down.
"""

from __future__ import annotations

import os

import numpy as np

from mjnav.physics import constants as K
from mjnav.physics.mj import mujoco
from mjnav.physics.world import World

_OFF_FLAGS = (
    mujoco.mjtRndFlag.mjRND_SHADOW,
    mujoco.mjtRndFlag.mjRND_REFLECTION,
    mujoco.mjtRndFlag.mjRND_SKYBOX,
)
#: Tessellation of the egocentric cameras' renderers: (numquads, numslices, numstacks).
#: MuJoCo's default (4, 28, 16) draws each box face as 4×4 quads and each cylinder with
#: 28 slices; software rendering pays per vertex, and a flat face under the headlight
#: looks the same as one quad. Measured (56×56, 40 geoms, llvmpipe): 0.16 ms a frame
#: against 0.7–1.2 ms, with the same pixels (tests/physics/test_perception.py).
#: The overview and first-person renderers keep the model's own settings.
EGO_TESSELLATION = (1, 8, 4)
#: Scene slots beyond two per model geom (MuJoCo warns, mjWARN_VGEOMFULL, when a scene
#: overflows; ``World.check_fault`` does not count that warning).
SCENE_SPARE_GEOMS = 100


def _without_goal() -> mujoco.MjvOption:
    """Scene options of a camera that does not see the goal pad (``constants.GOAL_GROUP``)."""
    option = mujoco.MjvOption()
    option.geomgroup[K.GOAL_GROUP] = 0
    return option


class Cameras:
    """Renders images of ``world``; one renderer per image size, made on first use."""

    def __init__(self, world: World, ego_size: int):
        self.world = world
        self.ego_size = ego_size
        self._renderers: dict[tuple[int, int], mujoco.Renderer] = {}
        self._pid = os.getpid()
        self.n_renders = 0
        self._no_goal = _without_goal()

    def _renderer(self, height: int, width: int, coarse: bool = False) -> mujoco.Renderer:
        if self._pid != os.getpid():
            # Inherited across a fork: those contexts are the parent's; never touch them.
            for renderer in self._renderers.values():
                _disown(renderer)
            self._renderers = {}
            self._pid = os.getpid()
        key = (height, width, coarse)
        renderer = self._renderers.get(key)
        if renderer is None:
            # The GL context takes the tessellation from the model when it is made.
            quality = self.world.model.vis.quality
            saved = (quality.numquads, quality.numslices, quality.numstacks)
            if coarse:
                quality.numquads, quality.numslices, quality.numstacks = EGO_TESSELLATION
            try:
                # The scene holds every geom of the model once (no decorations are on);
                # Renderer's default of 10,000 slots costs ~20 ms to allocate per episode.
                max_geom = 2 * self.world.model.ngeom + SCENE_SPARE_GEOMS
                renderer = mujoco.Renderer(self.world.model, height, width, max_geom=max_geom)
            finally:
                quality.numquads, quality.numslices, quality.numstacks = saved
            for flag in _OFF_FLAGS:
                renderer.scene.flags[flag] = 0
            self._renderers[key] = renderer
        return renderer

    def _render(
        self, camera: int, height: int, width: int, coarse: bool = False, goal: bool = True
    ) -> np.ndarray:
        renderer = self._renderer(height, width, coarse)
        option = None if goal else self._no_goal
        renderer.update_scene(self.world.data, camera=camera, scene_option=option)
        self.n_renders += 1
        return renderer.render()

    def ego(self, robot: int, goal: bool = True) -> np.ndarray:
        """Robot ``robot``'s top-down view, uint8 (ego_size, ego_size, 3), north up;
        without ``goal`` the goal pad is not drawn (the floor shows through)."""
        s = self.ego_size
        return self._render(self.world.robots[robot].ego_camera, s, s, coarse=True, goal=goal)

    def fpv(self, robot: int, height: int = 120, width: int = 160) -> np.ndarray:
        """Robot ``robot``'s forward-looking first-person view."""
        return self._render(self.world.robots[robot].fpv_camera, height, width)

    def overview(self, size: int = 480) -> np.ndarray:
        """The whole arena from above, uint8 (size, size, 3)."""
        return self._render(self.world.overview_camera, size, size)

    def close(self) -> None:
        if self._pid == os.getpid():
            for renderer in self._renderers.values():
                renderer.close()
        self._renderers = {}


def _disown(renderer: mujoco.Renderer) -> None:
    """Make a renderer inherited from a parent process forget its GL objects unfreed."""
    # Its __del__ would otherwise free the parent's contexts from this process.
    renderer._mjr_context = None
    renderer._gl_context = None
