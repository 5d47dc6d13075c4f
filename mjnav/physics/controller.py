"""The discretizing waypoint controller: one grid move as differential-drive commands.

Pure Python, no MuJoCo: it maps a pose and a target point to wheel speeds, so it is
tested on its own with an ideal unicycle model. A move is: turn in place towards the
target cell's centre (or away from it, to drive backwards when that turns less),
then drive with heading correction on a braking profile, and stop within a position
tolerance. Kinematics (wheel radius r, base b): v = r (ω_R + ω_L) / 2,
yaw rate = r (ω_R − ω_L) / b.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum
from typing import NamedTuple

from mjnav.physics.frames import wrap_angle

#: Heading gain (1/s) of the last part of a turn in place, and while driving.
TURN_GAIN = 20.0
HEADING_GAIN = 8.0
#: Position gain (1/s) of the final approach: speed = gain × distance near the target.
APPROACH_GAIN = 20.0
#: Braking profiles plan with this fraction of max_accel (lower it for margin; the LAG
#: look-ahead below already covers the wheels' lag behind the commands).
BRAKE_FRACTION = 1.0
#: Seconds the chassis lags a speed command; the braking profile looks this far ahead.
LAG = 0.03
#: Below this distance (m) the bearing to the target is too noisy to steer by.
STEER_MIN_DISTANCE = 0.06
#: Turning in place ends once the yaw rate is below this (rad/s), so the drive starts straight.
SETTLED_YAW_RATE = 1.5
#: While driving, a target more than this far off the heading (rad) means: turn again.
REAIM_ANGLE = 0.7


@dataclass(frozen=True)
class DriveLimits:
    """Robot geometry and control limits (metres, seconds, radians)."""

    wheel_radius: float
    wheel_base: float
    max_wheel_speed: float
    """rad/s"""
    max_accel: float
    """Acceleration and braking the speed profile plans with, m/s²."""
    max_turn_rate: float
    """rad/s"""
    position_tolerance: float
    heading_tolerance: float
    settle_speed: float
    """m/s"""
    control_dt: float
    """Seconds between two ``command`` calls."""
    allow_reverse: bool = True

    @property
    def max_speed(self) -> float:
        return self.max_wheel_speed * self.wheel_radius


class Phase(Enum):
    IDLE = "idle"
    TURN = "turn"
    DRIVE = "drive"
    DONE = "done"


class Pose(NamedTuple):
    """Planar pose: x, y in metres (x east, y north), yaw in radians (0 = east)."""

    x: float
    y: float
    yaw: float


class WaypointController:
    """Drives one robot to one target point; ``command`` is called every control tick."""

    def __init__(self, limits: DriveLimits):
        self.limits = limits
        self.phase = Phase.IDLE
        self.target: tuple[float, float] | None = None
        self._direction = 1.0  # +1 forward, -1 backward for this leg
        self._v = 0.0  # last commanded forward speed, for the acceleration ramp

    @property
    def done(self) -> bool:
        """Settled at the target, or never given one."""
        return self.phase in (Phase.IDLE, Phase.DONE)

    def start(self, pose: Pose, target: tuple[float, float]) -> None:
        """Begin a move to ``target`` (x, y)."""
        self.target = target
        self._aim(pose)

    def stop(self) -> None:
        """Forget the target; the robot brakes where it is."""
        self.phase = Phase.IDLE
        self.target = None
        self._v = 0.0

    def _aim(self, pose: Pose) -> None:
        """Turn in place next; drive backwards if that needs the smaller turn."""
        assert self.target is not None
        bearing = math.atan2(self.target[1] - pose.y, self.target[0] - pose.x)
        reverse = self.limits.allow_reverse and abs(wrap_angle(bearing - pose.yaw)) > math.pi / 2
        self._direction = -1.0 if reverse else 1.0
        self.phase = Phase.TURN
        self._v = 0.0

    def command(
        self, pose: Pose, speed: float, yaw_rate: float, may_drive: bool = True
    ) -> tuple[float, float]:
        """Wheel speeds (left, right) in rad/s for this tick.

        Args:
            pose: the robot's pose now.
            speed: its planar speed now, m/s; yaw_rate: its yaw rate, rad/s.
            may_drive: False holds it in its cell (it may still turn in place), e.g.
                while the robot ahead has not yet left the target cell.
        """
        lim = self.limits
        if self.target is None or self.phase is Phase.DONE:
            return 0.0, 0.0
        dx, dy = self.target[0] - pose.x, self.target[1] - pose.y
        dist = math.hypot(dx, dy)
        if dist < lim.position_tolerance:
            # Inside the tolerance: brake and wait until the robot is still.
            if speed < lim.settle_speed and abs(yaw_rate) < SETTLED_YAW_RATE:
                self.phase = Phase.DONE
            self._v = 0.0
            return 0.0, 0.0
        bearing = math.atan2(dy, dx) + (math.pi if self._direction < 0 else 0.0)
        error = wrap_angle(bearing - pose.yaw)
        if self.phase is Phase.DRIVE and dist > STEER_MIN_DISTANCE and abs(error) > REAIM_ANGLE:
            self._aim(pose)
        if self.phase is Phase.TURN:
            aligned = abs(error) < lim.heading_tolerance and abs(yaw_rate) < SETTLED_YAW_RATE
            if not (aligned and may_drive):
                return self._wheels(0.0, self._turn_rate(error))
            self.phase = Phase.DRIVE
        return self._drive(pose, dx, dy, dist, error, speed)

    def _turn_rate(self, error: float) -> float:
        """Yaw rate of a turn in place: a braking profile, then proportional near zero."""
        lim = self.limits
        # Wheels at max_accel in opposite directions give this angular acceleration.
        alpha = 2.0 * lim.max_accel / lim.wheel_base
        rate = min(math.sqrt(2.0 * BRAKE_FRACTION * alpha * abs(error)), TURN_GAIN * abs(error))
        return math.copysign(rate, error)

    def _drive(
        self, pose: Pose, dx: float, dy: float, dist: float, error: float, speed: float
    ) -> tuple[float, float]:
        lim = self.limits
        # Signed distance along the body axis (positive ahead of the nose).
        along = dx * math.cos(pose.yaw) + dy * math.sin(pose.yaw)
        if dist > STEER_MIN_DISTANCE:
            yaw_rate = HEADING_GAIN * error
            alignment = max(0.0, math.cos(error))
        else:
            alignment = 1.0
            yaw_rate = 0.0  # the bearing is noise this close: hold the heading
            if abs(along) < 0.5 * dist:
                # Mostly sideways of the target: cannot get there straight.
                self._aim(pose)
                return 0.0, 0.0
        reach = max(0.0, abs(along) - LAG * speed)
        brake = BRAKE_FRACTION * lim.max_accel
        magnitude = min(lim.max_speed, math.sqrt(2.0 * brake * reach), APPROACH_GAIN * reach)
        target_v = math.copysign(magnitude * alignment, along)
        # Ramp the speed: a wheel at its torque limit cannot also steer.
        dv = lim.max_accel * lim.control_dt
        self._v = max(self._v - dv, min(self._v + dv, target_v))
        return self._wheels(self._v, yaw_rate)

    def _wheels(self, v: float, yaw_rate: float) -> tuple[float, float]:
        """Wheel speeds for (v, yaw rate); the yaw rate keeps priority under the speed limit."""
        lim = self.limits
        yaw_rate = max(-lim.max_turn_rate, min(lim.max_turn_rate, yaw_rate))
        half = 0.5 * yaw_rate * lim.wheel_base
        room = max(0.0, lim.max_speed - abs(half))
        v = max(-room, min(room, v))
        return (v - half) / lim.wheel_radius, (v + half) / lim.wheel_radius


def unicycle_step(pose: Pose, left: float, right: float, limits: DriveLimits, dt: float) -> Pose:
    """Ideal differential-drive motion for ``dt`` seconds (for tests and planning)."""
    v = 0.5 * limits.wheel_radius * (left + right)
    w = limits.wheel_radius * (right - left) / limits.wheel_base
    yaw = pose.yaw + w * dt
    mid = pose.yaw + 0.5 * w * dt
    return Pose(pose.x + v * math.cos(mid) * dt, pose.y + v * math.sin(mid) * dt, wrap_angle(yaw))
