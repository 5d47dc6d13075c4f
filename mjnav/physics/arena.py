"""The arena builder: a maze layout as an MJCF world, robots attached at their starts.

Floor, merged wall boxes (``mjnav.physics.boxes``), a flat goal pad that nothing
collides with, lights and an overview camera. Walls only collide with robot chassis
(contype/conaffinity bits in ``constants``), so the broad phase tests no wall-wall or
wall-floor pairs. Rendering settings are those of a fast top-down camera: no shadows,
reflections or skybox.
"""

from __future__ import annotations

import math

from mjnav.physics import constants as K
from mjnav.physics.boxes import merge_wall_boxes
from mjnav.physics.config import PhysicsConfig
from mjnav.physics.frames import cell_center
from mjnav.physics.mj import mjcf
from mjnav.physics.robot import RobotBuilder
from mjnav.physics.variation import TEXTURED
from mjnav.world.colors import FLOOR_PAINT, GOAL_PAINT, WALL_PAINT
from mjnav.world.maze import Layout

#: Largest frame (pixels) an offscreen renderer of this world may draw, for videos.
MAX_RENDER_SIZE = 1024
OVERVIEW_FOVY = 45.0
#: The grain textures (``PhysicsConfig.texture_noise``): texels a side, texels a cell.
GRAIN_TEXELS = 64
GRAIN_TEXELS_PER_CELL = 4


class ArenaBuilder:
    """The world of one layout; ``robots`` are attached at ``layout.starts``."""

    def __init__(self, layout: Layout, config: PhysicsConfig, view: int):
        self._layout = layout
        self._config = config
        root = mjcf.RootElement(model="mjnav_arena")
        root.option.timestep = config.timestep
        root.option.integrator = "implicitfast"
        root.visual.quality.shadowsize = 0
        # No multisampling: resolving it costs more than drawing a 56 px frame.
        root.visual.quality.offsamples = 0
        root.visual.__getattr__("global").offwidth = MAX_RENDER_SIZE
        root.visual.__getattr__("global").offheight = MAX_RENDER_SIZE
        root.visual.headlight.ambient = [0.35, 0.35, 0.35]
        root.visual.headlight.diffuse = [0.4, 0.4, 0.4]
        root.visual.headlight.specular = [0.0, 0.0, 0.0]
        self._root = root
        self._add_materials()
        self._add_floor_and_goal()
        self._add_walls()
        self._add_lights_and_camera()
        height = config.camera_height_cells * config.cell_size
        self._robots = [
            RobotBuilder(i, view, config.cell_size, height) for i in range(layout.n_agents)
        ]
        self._base_joints = []
        for robot, start in zip(self._robots, layout.starts, strict=True):
            x, y = cell_center(start, layout.shape[0], config.cell_size)
            frame = root.attach(robot.mjcf_model)
            frame.pos = [x, y, 0.0]
            self._base_joints.append(add_base_joints(frame))

    @property
    def mjcf_model(self) -> mjcf.RootElement:
        return self._root

    @property
    def overview_camera(self) -> mjcf.Element:
        """The camera above the whole maze."""
        return self._overview

    @property
    def robots(self) -> list[RobotBuilder]:
        """The robots, in agent order."""
        return list(self._robots)

    def base_joints(self, robot: int) -> list[mjcf.Element]:
        """Robot ``robot``'s base joints on its attachment frame (``constants.BASE_JOINTS``)."""
        return list(self._base_joints[robot])

    def _add_materials(self) -> None:
        grain = self._config.texture_noise > 0
        for name, rgb in (("floor", FLOOR_PAINT), ("wall", WALL_PAINT), ("goal", GOAL_PAINT)):
            texture = {}
            if grain and name in TEXTURED:
                # White for now: mjnav.physics.variation draws the grain per episode.
                self._root.asset.add(
                    "texture",
                    name=TEXTURED[name],
                    type="2d",
                    builtin="flat",
                    width=GRAIN_TEXELS,
                    height=GRAIN_TEXELS,
                    rgb1=[1, 1, 1],
                )
                repeat = GRAIN_TEXELS_PER_CELL / (GRAIN_TEXELS * self._config.cell_size)
                texture = {
                    "texture": TEXTURED[name],
                    "texuniform": True,
                    "texrepeat": [repeat, repeat],
                }
            self._root.asset.add(
                "material", name=name, rgba=[*rgb, 1.0], specular=0.0, shininess=0.0, **texture
            )

    def _add_floor_and_goal(self) -> None:
        h, w = self._layout.shape
        cs = self._config.cell_size
        self._root.worldbody.add(
            "geom",
            name=K.FLOOR_GEOM,
            type="plane",
            # The third size is the spacing of the plane's render grid: one quad is enough.
            size=[w * cs / 2, h * cs / 2, max(h, w) * cs],
            pos=[w * cs / 2, h * cs / 2, 0.0],
            material="floor",
            contype=K.FLOOR_BIT,
            conaffinity=0,
            friction=[1.0, 0.005, 0.0001],
        )
        gx, gy = cell_center(self._layout.goal, h, cs)
        self._root.worldbody.add(
            "geom",
            name=K.GOAL_GEOM,
            type="box",
            size=[0.45 * cs, 0.45 * cs, 0.002],
            pos=[gx, gy, 0.002],
            material="goal",
            group=K.GOAL_GROUP,
            contype=0,
            conaffinity=0,
        )

    def _add_walls(self) -> None:
        h = self._layout.shape[0]
        cs = self._config.cell_size
        wh = self._config.wall_height
        for i, box in enumerate(merge_wall_boxes(self._layout.walls)):
            # Row r spans y in [(h - r - 1)·cs, (h - r)·cs): box rows [row0, row1).
            x0, x1 = box.col0 * cs, box.col1 * cs
            y0, y1 = (h - box.row1) * cs, (h - box.row0) * cs
            self._root.worldbody.add(
                "geom",
                name=f"{K.WALL_GEOM_PREFIX}{i}",
                type="box",
                size=[(x1 - x0) / 2, (y1 - y0) / 2, wh / 2],
                pos=[(x0 + x1) / 2, (y0 + y1) / 2, wh / 2],
                material="wall",
                contype=K.WALL_BIT,
                conaffinity=0,
            )

    def _add_lights_and_camera(self) -> None:
        h, w = self._layout.shape
        cs = self._config.cell_size
        cx, cy = w * cs / 2, h * cs / 2
        self._root.worldbody.add(
            "light",
            pos=[cx, cy, 6.0],
            dir=[0.25, 0.15, -1.0],
            directional=True,
            diffuse=[0.45, 0.45, 0.45],
            specular=[0.0, 0.0, 0.0],
            castshadow=False,
        )
        half_extent = 0.5 * max(h, w) * cs * 1.04
        height = half_extent / math.tan(math.radians(OVERVIEW_FOVY / 2)) + self._config.wall_height
        self._overview = self._root.worldbody.add(
            "camera", name=K.OVERVIEW_CAMERA, pos=[cx, cy, height], fovy=OVERVIEW_FOVY
        )


def add_base_joints(frame: mjcf.Element) -> list[mjcf.Element]:
    """Planar base joints on a robot's attachment frame: x, y, z slides and a yaw hinge.

    A floor robot on a free joint rocks on its casters under every wheel torque
    (MuJoCo's soft contacts make that a bounce that lifts the wheels); with pitch and
    roll locked the wheels keep their load, and the solver has two contacts per robot.
    """
    return [
        frame.add("joint", name=name, type=kind, axis=axis, damping=0.0, armature=0.0)
        for name, kind, axis in K.BASE_JOINTS
    ]
