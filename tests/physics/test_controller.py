"""The waypoint controller on an ideal unicycle: it reaches each target and settles."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjnav.physics.controller import DriveLimits, Phase, Pose, WaypointController, unicycle_step

LIMITS = DriveLimits(
    wheel_radius=0.04,
    wheel_base=0.22,
    max_wheel_speed=60.0,
    max_accel=10.0,
    max_turn_rate=20.0,
    position_tolerance=0.025,
    heading_tolerance=0.2,
    settle_speed=0.08,
    control_dt=0.02,
)


def drive(ctrl: WaypointController, pose: Pose, seconds: float = 3.0) -> tuple[Pose, float]:
    dt = LIMITS.control_dt
    v = w = 0.0
    t = 0.0
    while t < seconds and not ctrl.done:
        left, right = ctrl.command(pose, abs(v), w)
        assert abs(left) <= LIMITS.max_wheel_speed + 1e-9
        assert abs(right) <= LIMITS.max_wheel_speed + 1e-9
        new = unicycle_step(pose, left, right, LIMITS, dt)
        v = math.hypot(new.x - pose.x, new.y - pose.y) / dt
        w = (new.yaw - pose.yaw) / dt
        pose, t = new, t + dt
    return pose, t


@pytest.mark.parametrize("target", [(0.5, 0.0), (0.0, 0.5), (-0.5, 0.0), (0.0, -0.5)])
def test_each_direction_reaches_the_cell_centre(target):
    ctrl = WaypointController(LIMITS)
    ctrl.start(Pose(0.0, 0.0, 0.0), target)
    pose, t = drive(ctrl, Pose(0.0, 0.0, 0.0))
    assert ctrl.phase is Phase.DONE
    assert math.hypot(pose.x - target[0], pose.y - target[1]) < LIMITS.position_tolerance
    assert t < 1.5


@settings(max_examples=100, deadline=None)
@given(
    x=st.floats(-0.05, 0.05),
    y=st.floats(-0.05, 0.05),
    yaw=st.floats(-math.pi, math.pi),
    move=st.integers(0, 3),
)
def test_reaches_from_any_start_pose(x, y, yaw, move):
    target = [(0.0, 0.5), (0.0, -0.5), (-0.5, 0.0), (0.5, 0.0)][move]
    ctrl = WaypointController(LIMITS)
    start = Pose(x, y, yaw)
    ctrl.start(start, target)
    pose, _ = drive(ctrl, start)
    assert ctrl.done
    assert math.hypot(pose.x - target[0], pose.y - target[1]) < LIMITS.position_tolerance


def test_waits_in_place_when_not_allowed_to_drive():
    ctrl = WaypointController(LIMITS)
    pose = Pose(0.0, 0.0, 0.0)
    ctrl.start(pose, (0.0, 0.5))
    for _ in range(50):
        left, right = ctrl.command(pose, 0.0, 0.0, may_drive=False)
        pose = unicycle_step(pose, left, right, LIMITS, LIMITS.control_dt)
    assert math.hypot(pose.x, pose.y) < 1e-6  # turned in place, never drove
    assert abs(pose.yaw - math.pi / 2) < 0.2 or abs(pose.yaw + math.pi / 2) < 0.2


def test_reverse_drives_backwards_instead_of_turning_around():
    ctrl = WaypointController(LIMITS)
    start = Pose(0.0, 0.0, 0.0)
    ctrl.start(start, (-0.5, 0.0))
    pose, _ = drive(ctrl, start)
    assert abs(pose.yaw) < 0.2  # still facing east
    assert abs(pose.x + 0.5) < LIMITS.position_tolerance
