"""A compiled arena: the MuJoCo model and data of one layout, and fast accessors.

``World`` compiles an ``ArenaBuilder`` and resolves every name once into indices, so
the control loop reads poses and writes wheel speeds through plain arrays. It also
owns the fault check (MuJoCo's warning counters) and the per-robot collision mode.
"""

from __future__ import annotations

import math

import numpy as np

from mjnav.physics import constants as K
from mjnav.physics.arena import ArenaBuilder
from mjnav.physics.config import PhysicsConfig
from mjnav.physics.controller import Pose
from mjnav.physics.frames import cell_of, wrap_angle
from mjnav.physics.mj import mujoco
from mjnav.world.maze import Cell, Layout

#: Warnings that mean the simulation diverged (MuJoCo then resets the state itself).
_FAULT_WARNINGS = (
    mujoco.mjtWarning.mjWARN_BADQPOS,
    mujoco.mjtWarning.mjWARN_BADQVEL,
    mujoco.mjtWarning.mjWARN_BADQACC,
)
_SOLID = (K.ROBOT_BIT, K.WALL_BIT | K.ROBOT_BIT)
# A ghost still meets walls but no other robot: robots may share the goal cell.
_GHOST = (0, K.WALL_BIT)


class World:
    """Model, data and index tables of one layout with ``layout.n_agents`` robots."""

    def __init__(self, layout: Layout, config: PhysicsConfig, view: int):
        self.layout = layout
        self.config = config
        arena = ArenaBuilder(layout, config, view)
        root = arena.mjcf_model
        self.model = mujoco.MjModel.from_xml_string(root.to_xml_string(), root.get_assets())
        self.data = mujoco.MjData(self.model)
        m = self.model
        n = layout.n_agents

        def idx(kind: mujoco.mjtObj, name: str) -> int:
            i = mujoco.mj_name2id(m, kind, name)
            if i < 0:
                raise KeyError(f"no {kind.name} named {name!r} in the compiled arena")
            return i

        body, geom, act, cam = (
            mujoco.mjtObj.mjOBJ_BODY,
            mujoco.mjtObj.mjOBJ_GEOM,
            mujoco.mjtObj.mjOBJ_ACTUATOR,
            mujoco.mjtObj.mjOBJ_CAMERA,
        )
        chassis = [idx(body, K.scoped(i, K.CHASSIS_BODY)) for i in range(n)]
        # The attachment frame above each chassis holds the base joints (constants.BASE_JOINTS).
        frames = [int(m.body_parentid[b]) for b in chassis]
        base = [int(m.body_jntadr[f]) for f in frames]
        self.qpos_adr = [int(m.jnt_qposadr[j]) for j in base]
        self.qvel_adr = [int(m.jnt_dofadr[j]) for j in base]
        # Slide joints measure from the frame's position (the start cell's centre).
        self.origins = [(float(m.body_pos[f][0]), float(m.body_pos[f][1])) for f in frames]
        self.chassis_geoms = [idx(geom, K.scoped(i, K.CHASSIS_GEOM)) for i in range(n)]
        self.left_act = [idx(act, K.scoped(i, K.LEFT_ACTUATOR)) for i in range(n)]
        self.right_act = [idx(act, K.scoped(i, K.RIGHT_ACTUATOR)) for i in range(n)]
        self.ego_cameras = [idx(cam, K.scoped(i, K.EGO_CAMERA)) for i in range(n)]
        self.fpv_cameras = [idx(cam, K.scoped(i, K.FPV_CAMERA)) for i in range(n)]
        self.overview_camera = idx(cam, K.OVERVIEW_CAMERA)
        self.robot_of_geom = np.full(m.ngeom, -1, dtype=np.int64)
        self.robot_of_geom[self.chassis_geoms] = np.arange(n)
        self.n_physics_steps = 0
        # Views into data.warning, bound once: they follow the counters as they change.
        self._warnings = [self.data.warning[w] for w in _FAULT_WARNINGS]
        self._warnings_seen = 0
        # Each wheel is a sphere on a plane: exactly one contact each, always there.
        self._wheel_contacts = 2 * n
        self._no_bumps = np.zeros(n, bool)
        mujoco.mj_forward(m, self.data)

    @property
    def n_robots(self) -> int:
        return len(self.qpos_adr)

    @property
    def time(self) -> float:
        return float(self.data.time)

    def poses(self) -> list[Pose]:
        q = self.data.qpos.tolist()
        return [
            Pose(x0 + q[a], y0 + q[a + 1], wrap_angle(q[a + 3]))
            for a, (x0, y0) in zip(self.qpos_adr, self.origins, strict=True)
        ]

    def cells(self) -> list[Cell]:
        h, cs = self.layout.shape[0], self.config.cell_size
        return [cell_of(p.x, p.y, h, cs) for p in self.poses()]

    def set_wheels(self, commands: list[tuple[float, float]]) -> None:
        ctrl = self.data.ctrl
        for i, (left, right) in enumerate(commands):
            ctrl[self.left_act[i]] = left
            ctrl[self.right_act[i]] = right

    def set_ghost(self, robot: int, ghost: bool) -> None:
        """A ghost robot collides with walls only (it is parked on, or entering, the goal)."""
        g = self.chassis_geoms[robot]
        self.model.geom_contype[g], self.model.geom_conaffinity[g] = _GHOST if ghost else _SOLID

    def bumped_mask(self) -> np.ndarray:
        """bool (n_robots,): the chassis touches a wall or another robot now (read only)."""
        ncon = self.data.ncon
        if ncon <= self._wheel_contacts:
            return self._no_bumps  # only the wheels' floor contacts
        hits = self.robot_of_geom[self.data.contact.geom[:ncon]]
        mask = np.zeros(self.n_robots, bool)
        mask[hits[hits >= 0]] = True
        return mask

    def step(self, n: int) -> None:
        """Advance ``n`` physics steps (``check_fault`` says whether they diverged)."""
        mujoco.mj_step(self.model, self.data, n)
        self.n_physics_steps += n

    def forward(self) -> None:
        """Recompute the derived quantities (poses, camera frames) after a model change."""
        mujoco.mj_forward(self.model, self.data)

    def check_fault(self) -> str | None:
        """The first divergence since the last check, from MuJoCo's warning counters."""
        counts = [w.number for w in self._warnings]
        total = sum(counts)
        if total == self._warnings_seen and math.isfinite(float(self.data.qpos.sum())):
            return None
        self._warnings_seen = total
        names = [w.name for w, c in zip(_FAULT_WARNINGS, counts, strict=True) if c]
        return (
            f"physics diverged at t={self.time:.3f} s ({', '.join(names) or 'non-finite qpos'}); "
            "MuJoCo reset the state, so the episode cannot go on"
        )
