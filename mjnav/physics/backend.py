"""``MujocoBackend``: the ``mjnav.envs.env.Backend`` protocol carried out in physics.

One decision step: each robot reads the tile ahead from its own camera's segmented
tiles, the team plans with the grid rules on what it perceives
(``mjnav.physics.planning``), then the waypoint controller of every driving robot
steers its wheels until every robot has settled (``mjnav.physics.drive.tick``, one
compiled call per control tick for all robots); a robot that touches a wall or a
robot on the way drives back to its own cell centre. The cells reported are where the
robots physically are. Observations are rendered once everything has settled.

A robot outside ``NavConfig.goal_seen_by`` renders its camera with the goal pad's geom
group switched off (``Cameras.ego(..., goal=False)``), rather than having GOAL masked
out of its segmented tiles: its sensor never sees the pad, so its ``image`` carries no
goal either, and a robot waiting on the goal segments as AGENT over the bare floor,
exactly the tile the grid gives (masking GOAL to FLOOR would erase that robot). The
oracle perception and ``tiles_true`` read the same goal-less map.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from mjnav.physics import constants as K
from mjnav.physics import drive
from mjnav.physics import planning as P
from mjnav.physics.cameras import Cameras
from mjnav.physics.config import REALISM_KEYS, PhysicsConfig
from mjnav.physics.controller import DriveLimits
from mjnav.physics.perception import add_pixel_noise, segment_tiles
from mjnav.physics.variation import shaken, vary_appearance
from mjnav.physics.world import World
from mjnav.world.config import NavConfig
from mjnav.world.maze import Cell, Layout
from mjnav.world.tiles import observe_tiles, static_map

#: A leader has left a cell once its centre is this far (in cells) beyond the cell's edge
#: plus its own radius, so a follower entering cannot touch it.
LEADER_CLEARANCE = 0.04

FrameCallback = Callable[["MujocoBackend"], None]
#: Outcome members by value (a list index is faster than calling the enum).
_OUTCOMES = list(P.Outcome)


def drive_limits(config: PhysicsConfig) -> DriveLimits:
    return DriveLimits(
        wheel_radius=K.WHEEL_RADIUS,
        wheel_base=K.WHEEL_BASE,
        max_wheel_speed=config.max_wheel_speed,
        max_accel=config.max_accel,
        max_turn_rate=config.max_turn_rate,
        position_tolerance=config.position_tolerance,
        heading_tolerance=config.heading_tolerance,
        settle_speed=config.settle_speed,
        control_dt=config.control_dt,
        allow_reverse=config.allow_reverse,
    )


class MujocoBackend:
    """Differential-drive robots in a MuJoCo maze, behind the grid world's interface.

    Attributes:
        frame_callback: called with the backend after every controller tick of a step
            (intermediate physics states, for smooth videos); None to skip.
    """

    def __init__(self, nav: NavConfig, physics: PhysicsConfig | None = None):
        self.nav = nav
        self.config = physics or PhysicsConfig()
        self.frame_callback: FrameCallback | None = None
        self.world: World | None = None
        self.cameras: Cameras | None = None
        self._lim = drive_limits(self.config).as_array()
        #: A leader has left a cell once its centre is this far from the cell's centre.
        self._reach = (0.5 + LEADER_CLEARANCE) * self.config.cell_size + K.ROBOT_RADIUS
        self._tiles: list[np.ndarray] | None = None
        self.last_images: list[np.ndarray] | None = None

    # -- Backend protocol ----------------------------------------------------------
    def reset(self, layout: Layout, rng: np.random.Generator | None = None) -> list[dict[str, Any]]:
        """Build the world of ``layout``. ``rng`` draws the episode's realism (camera
        noise, lights, paints, textures, camera mounts, wheel slip); it is needed when
        any of those options is on (the env passes its seeded stream)."""
        if rng is None and self.config.randomises:
            on = [k for k in REALISM_KEYS if getattr(self.config, k)]
            raise ValueError(
                f"the realism options {', '.join(on)} need a numpy Generator in reset(); got None"
            )
        self._rng = rng
        self._close_cameras()
        self.world = World(layout, self.config, self.nav.view)
        if rng is not None:
            robots = self.world.robots
            vary_appearance(
                self.world.model,
                self.config,
                rng,
                [r.ego_camera for r in robots],
                [r.materials for r in robots],
            )
            self.world.forward()  # the cameras' poses from the varied mounts
        self.cameras = Cameras(self.world, self.nav.view * self.config.px_per_tile)
        seen = static_map(layout, self.nav.view)
        hidden = seen
        if self.nav.goal_seen_by is not None:
            hidden = static_map(layout, self.nav.view, show_goal=False)
        self._maps = [seen if self.nav.sees_goal(i) else hidden for i in range(layout.n_agents)]
        w = self.world
        self._plan = np.zeros((w.n_robots, 7), np.int64)  # drive.begin's input
        data = w.data
        self._drive_state = drive.DriveState.allocate(
            w.robots, data.qpos, data.qvel, data.ctrl, self._lim, self._reach
        )
        self._tiles = None
        self.last_images = None
        starts = list(layout.starts)
        return self._extra(starts, [P.Outcome.NONE] * len(starts), None)

    def execute(
        self, positions: list[Cell], moves: list[int], arrived: list[bool]
    ) -> tuple[list[Cell], list[int], list[dict[str, Any]]]:
        world = self._world()
        layout = world.layout
        tiles = self._tiles if self._tiles is not None else self._perceive(positions)
        sees_wall = [P.wall_ahead(t, m) for t, m in zip(tiles, moves, strict=True)]
        plan = P.plan_moves(positions, moves, arrived, sees_wall, layout.shape, layout.goal)
        for i in range(world.n_robots):
            world.set_ghost(i, arrived[i] or plan.targets[i] == layout.goal)
        outcomes, fault = self._drive(positions, plan, arrived)
        self._tiles = None
        if fault is not None:
            return list(positions), [0] * world.n_robots, self._extra(positions, outcomes, fault)
        cells = world.cells()
        new = [positions[i] if arrived[i] else cells[i] for i in range(world.n_robots)]
        collisions = [int(not arrived[i] and new[i] == positions[i]) for i in range(len(new))]
        return new, collisions, self._extra(new, outcomes, None)

    def observe(self, positions: list[Cell]) -> tuple[list[np.ndarray], list[dict[str, Any]]]:
        tiles = self._perceive(positions)
        self._tiles = tiles
        if self.config.return_image and self.last_images is not None:
            return tiles, [{"image": image} for image in self.last_images]
        return tiles, [{} for _ in tiles]

    @property
    def observation_extras(self) -> dict[str, Any]:
        """``image``: each robot's egocentric RGB frame, when ``return_image`` is set."""
        if not self.config.return_image:
            return {}
        from gymnasium import spaces

        side = self.nav.view * self.config.px_per_tile
        return {"image": spaces.Box(0, 255, shape=(side, side, 3), dtype=np.uint8)}

    def render(self, positions: list[Cell]) -> np.ndarray:
        assert self.cameras is not None, "render() before reset()"
        return self.cameras.overview()

    def close(self) -> None:
        self._close_cameras()
        self.world = None

    # -- internals -------------------------------------------------------------------
    def _world(self) -> World:
        if self.world is None:
            raise RuntimeError("the backend was used before reset()")
        return self.world

    def _close_cameras(self) -> None:
        if self.cameras is not None:
            self.cameras.close()
            self.cameras = None

    def true_tiles(self, positions: list[Cell]) -> list[np.ndarray]:
        view = self.nav.view
        return [observe_tiles(self._maps[i], positions, i, view) for i in range(len(positions))]

    def _perceive(self, positions: list[Cell]) -> list[np.ndarray]:
        """Each robot's tiles: segmented from its camera, or the ground truth (oracle)."""
        world = self._world()
        needs_images = self.config.perception == "camera" or self.config.return_image
        if needs_images:
            assert self.cameras is not None
            if self.config.camera_shake > 0:
                self._shake_cameras()
            self.last_images = [
                self.cameras.ego(i, goal=self.nav.sees_goal(i)) for i in range(world.n_robots)
            ]
            if self.config.pixel_noise > 0:
                assert self._rng is not None
                self.last_images = [
                    add_pixel_noise(im, self.config.pixel_noise, self._rng)
                    for im in self.last_images
                ]
        if self.config.perception == "oracle":
            return self.true_tiles(positions)
        view = self.nav.view
        smooth = self.config.pixel_noise > 0  # a noisy camera's images are denoised first
        balance = self.config.varies_scene  # the clean scene's gains are exactly 1
        return [segment_tiles(image, view, smooth, balance) for image in self.last_images or []]

    def _shake_cameras(self) -> None:
        """Tilt every egocentric camera by one frame's shake, for the next render (a track
        camera's orientation is ``cam_mat0`` until the next ``mj_step`` recomputes it)."""
        world = self._world()
        assert self._rng is not None
        xmat, mat0 = world.data.cam_xmat, world.model.cam_mat0
        for cam in (r.ego_camera for r in world.robots):
            xmat[cam] = shaken(mat0[cam], self.config.camera_shake, self._rng)

    def _drive(
        self, positions: list[Cell], plan: P.MovePlan, arrived: list[bool]
    ) -> tuple[list[P.Outcome], str | None]:
        """Run the controllers until all robots settle; (outcomes, fault or None)."""
        world = self._world()
        state = self._drive_state
        plan_in = self._plan
        for i, (cell, target) in enumerate(zip(positions, plan.targets, strict=True)):
            lead = plan.leaders[i]
            plan_in[i] = (
                *cell,
                *(target or (-1, -1)),
                -1 if lead is None else lead,
                plan.outcomes[i],
                arrived[i],
            )
        data = world.data
        drive.begin(state, plan_in, world.layout.shape[0], self.config.cell_size)
        state.deadline = world.time + self.config.move_time_budget
        # Bound once: this loop runs ~35 times a decision step, and it is the env's own time.
        every, callback = self.config.control_every, self.frame_callback
        tick, bumped, step, go_on = drive.tick, world.bumped_mask, world.step, drive.GO_ON
        robots = state.robots
        slipping = self.config.wheel_slip > 0
        if slipping:
            assert self._rng is not None
            low, draw, n = 1.0 - self.config.wheel_slip, self._rng.uniform, world.n_robots
            slip = robots["slip"]  # a view
            slip[:] = draw(low, 1.0, (n, 2))
        while tick(state, bumped(), data.time) == go_on:
            step(every)
            if slipping:
                slip[:] = draw(low, 1.0, (n, 2))
            if callback is not None:
                callback(self)
        # Checked once per decision step, not per physics call: a diverged state has been
        # reset by MuJoCo, so the drive ends by its time budget and reports it here.
        outcomes = [_OUTCOMES[o] for o in robots["outcome"].tolist()]
        fault = world.check_fault()
        if fault is not None:
            return outcomes, fault
        world.set_wheels([(0.0, 0.0)] * world.n_robots)
        for i, active in enumerate(robots["active"].tolist()):
            if active and not outcomes[i]:
                outcomes[i] = P.MOVED
        return outcomes, None

    def _extra(
        self, cells: list[Cell], outcomes: list[P.Outcome], fault: str | None
    ) -> list[dict[str, Any]]:
        world = self._world()
        truth = self.true_tiles(cells)
        extra = []
        for i, pose in enumerate(world.poses()):
            info: dict[str, Any] = {
                "pose": (pose.x, pose.y, pose.yaw),
                "outcome": outcomes[i],
                "sim_time": world.time,
                "tiles_true": truth[i],
            }
            if fault is not None:
                info["physics_error"] = fault
            extra.append(info)
        return extra
