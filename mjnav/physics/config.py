"""``PhysicsConfig``: the settings of the MuJoCo backend that the grid world lacks.

Keyword arguments of ``mjnav.parallel_env(backend="mujoco", ...)`` that are fields of
this class go here, the rest to ``mjnav.world.config.NavConfig``; both go through
``mjnav.world.config.from_dict``, which names unknown keys and wrong types.
"""

from __future__ import annotations

import difflib
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Any

from mjnav.world.config import ConfigError, from_dict

PERCEPTION_MODES = ("camera", "oracle")

#: The robot is 0.28 m across; below this cell size it no longer fits with a margin.
MIN_CELL_SIZE = 0.4


@dataclass(frozen=True)
class PhysicsConfig:
    """Physics, control and camera settings of the MuJoCo backend (SI units)."""

    cell_size: float = 0.5
    """Side of one grid cell, in metres."""
    wall_height: float = 0.25
    """Height of the wall boxes, in metres."""
    timestep: float = 0.01
    """Physics time step, in seconds."""
    control_every: int = 2
    """Physics steps per controller update (the controller runs at 1 / (timestep * this))."""
    px_per_tile: int = 8
    """Egocentric camera pixels per cell; the image is (view * px, view * px)."""
    camera_height_cells: float = 14.0
    """Height of the egocentric camera above the floor, in cells: higher means less parallax."""
    perception: str = "camera"
    """``camera``: tiles segmented from each robot's image; ``oracle``: ground-truth tiles."""
    return_image: bool = False
    """Add each robot's egocentric RGB image to its observation as ``image``."""
    max_wheel_speed: float = 60.0
    """Wheel speed limit, in rad/s (wheel radius 0.04 m: 2.4 m/s)."""
    max_accel: float = 8.0
    """Acceleration limit of the speed ramp, in m/s² (the wheels' traction allows about 11)."""
    max_turn_rate: float = 20.0
    """Turn-in-place yaw rate limit, in rad/s."""
    position_tolerance: float = 0.025
    """A move ends when the robot is this close to the cell centre, in metres."""
    heading_tolerance: float = 0.2
    """Turn in place until the heading error is below this, in radians."""
    settle_speed: float = 0.08
    """Linear speed (m/s) below which a robot at its target counts as settled."""
    move_time_budget: float = 3.0
    """Sim seconds one decision step may take before unfinished moves time out."""
    allow_reverse: bool = True
    """Drive backwards into a cell behind instead of turning around."""
    pixel_noise: float = 0.0
    """Standard deviation (0..255 units) of Gaussian noise on every channel of every pixel
    of the egocentric images, drawn each frame from the env's seeded stream; 0: none."""
    light_jitter: float = 0.0
    """Per episode, every light's intensity (the headlight's ambient and diffuse, the sun's
    diffuse) is scaled by a factor drawn uniformly in [1 − this, 1 + this]; 0: none."""
    light_tint: float = 0.0
    """Per episode, each colour channel of every light is scaled by a factor drawn
    uniformly in [1 − this, 1 + this] (a warm or cold light); 0: none."""
    light_tilt: float = 0.0
    """Per episode, the sun's direction is tilted by up to this many radians, in a
    uniformly drawn direction; 0: none."""

    def __post_init__(self) -> None:
        _check(self.cell_size >= MIN_CELL_SIZE, "cell_size", self.cell_size, f"≥ {MIN_CELL_SIZE} m")
        _check(self.wall_height > 0, "wall_height", self.wall_height, "> 0 m")
        _check(0 < self.timestep <= 0.02, "timestep", self.timestep, "in (0, 0.02] s")
        _check(self.control_every >= 1, "control_every", self.control_every, "≥ 1")
        _check(self.px_per_tile >= 4, "px_per_tile", self.px_per_tile, "≥ 4")
        _check(
            self.camera_height_cells >= 4, "camera_height_cells", self.camera_height_cells, "≥ 4"
        )
        _check(
            self.perception in PERCEPTION_MODES,
            "perception",
            self.perception,
            f"one of {PERCEPTION_MODES}",
        )
        for key in ("max_wheel_speed", "max_accel", "max_turn_rate", "settle_speed"):
            _check(getattr(self, key) > 0, key, getattr(self, key), "> 0")
        _check(
            0 < self.position_tolerance < 0.1 * self.cell_size,
            "position_tolerance",
            self.position_tolerance,
            f"in (0, {0.1 * self.cell_size}) m (10% of a cell)",
        )
        _check(
            0 < self.heading_tolerance < 0.5,
            "heading_tolerance",
            self.heading_tolerance,
            "in (0, 0.5) rad",
        )
        _check(self.move_time_budget > 0, "move_time_budget", self.move_time_budget, "> 0 s")
        _check(0 <= self.pixel_noise <= 64, "pixel_noise", self.pixel_noise, "in [0, 64]")
        for key in ("light_jitter", "light_tint"):
            _check(0 <= getattr(self, key) < 1, key, getattr(self, key), "in [0, 1)")
        _check(0 <= self.light_tilt <= 1.0, "light_tilt", self.light_tilt, "in [0, 1] rad")

    @property
    def randomises(self) -> bool:
        """Some option draws from the backend's generator."""
        return any(getattr(self, k) > 0 for k in ("pixel_noise", "light_jitter", "light_tint",
                                                   "light_tilt"))  # fmt: skip

    @property
    def control_dt(self) -> float:
        """Seconds between controller updates."""
        return self.timestep * self.control_every

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> PhysicsConfig:
        return from_dict(cls, values)


def _check(ok: bool, key: str, value: object, expected: str) -> None:
    if not ok:
        raise ConfigError(f"{key}={value!r} is invalid: expected {expected}")


PHYSICS_KEYS = frozenset(PhysicsConfig.__dataclass_fields__)


def split_overrides(
    overrides: Mapping[str, Any], backend: str
) -> tuple[dict[str, Any], dict[str, Any]]:
    """Split ``parallel_env`` keyword overrides into NavConfig and PhysicsConfig keys.

    Keys neither class knows stay with the NavConfig part for other backends (its
    ``from_dict`` names them); for ``mujoco`` the error names both classes.

    Raises:
        ConfigError: an unknown key (with the closest known one) for ``mujoco``, or
            physics keys given to another backend.
    """
    from mjnav.world.config import NavConfig

    nav_fields = set(NavConfig.__dataclass_fields__)
    if backend == "mujoco":
        known = sorted(nav_fields | PHYSICS_KEYS)
        for key in overrides:
            if key not in known:
                close = difflib.get_close_matches(key, known, n=1)
                hint = f" (did you mean {close[0]!r}?)" if close else ""
                raise ConfigError(
                    f"unknown NavConfig or PhysicsConfig key {key!r}{hint}; "
                    f"known keys: {', '.join(known)}"
                )
    phys = {k: v for k, v in overrides.items() if k in PHYSICS_KEYS}
    nav = {k: v for k, v in overrides.items() if k not in PHYSICS_KEYS}
    if phys and backend != "mujoco":
        raise ConfigError(
            f"{', '.join(sorted(phys))}: physics settings need backend='mujoco', got {backend!r}"
        )
    return nav, phys
