"""One control tick of every robot, compiled: poses from the physics state, the
backend's rules of a move (drive back home after a bump, wait for the robot ahead to
leave the target cell, the time budget) and the waypoint law of
``mjnav.physics.controller``, in one call.

The MuJoCo backend calls ``tick`` once per control period, between ``mj_step`` calls,
so the Python work of a decision step is one call per tick instead of a pose read,
a bump check and a controller call per robot (``mjnav bench physics`` measures it).
The arrays are the backend's, allocated once per episode (``DriveArrays``).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from mjnav.physics import controller as C
from mjnav.physics.planning import Outcome

# Columns of DriveArrays.index.
I_QPOS, I_QVEL, I_LEFT, I_RIGHT, I_LEADER = 0, 1, 2, 3, 4
# Columns of DriveArrays.frame.
F_X0, F_Y0, F_HOME_X, F_HOME_Y, F_CELL_X, F_CELL_Y = 0, 1, 2, 3, 4, 5
# Columns of DriveArrays.flags.
G_ACTIVE, G_RETURNING, G_OUTCOME = 0, 1, 2
#: What ``tick`` returns.
GO_ON, ALL_DONE, OUT_OF_TIME = 0, 1, 2

_BUMPED, _BLOCKED, _TIMEOUT = (
    int(Outcome.BUMPED_RETURNED),
    int(Outcome.BLOCKED),
    int(Outcome.TIMEOUT),
)


@dataclass
class DriveArrays:
    """The state of one decision step's drive, for ``n`` robots."""

    index: np.ndarray
    """int64 (n, 5): qpos and qvel address of the base joints, left and right actuator,
    the leader whose cell this robot enters (-1: none)."""
    frame: np.ndarray
    """float64 (n, 6): the slide joints' origin (x, y), the robot's own cell centre (where
    it returns to), the centre of the cell it enters."""
    flags: np.ndarray
    """int64 (n, 3): active (drives, or holds its place on the goal), returning home,
    outcome (``mjnav.physics.planning.Outcome``)."""
    states: np.ndarray
    """float64 (n, controller.N_STATE): each robot's controller."""
    commands: np.ndarray
    """float64 (n, 2): the wheel speeds of the last tick."""

    @classmethod
    def allocate(cls, qpos_adr: list[int], qvel_adr: list[int], left: list[int],
                 right: list[int], origins: list[tuple[float, float]]) -> DriveArrays:  # fmt: skip
        n = len(qpos_adr)
        index = np.zeros((n, 5), np.int64)
        index[:, I_QPOS], index[:, I_QVEL] = qpos_adr, qvel_adr
        index[:, I_LEFT], index[:, I_RIGHT] = left, right
        frame = np.zeros((n, 6))
        frame[:, [F_X0, F_Y0]] = origins
        states = np.zeros((n, C.N_STATE))
        states[:, C.S_DIRECTION] = 1.0
        return cls(index, frame, np.zeros((n, 3), np.int64), states, np.zeros((n, 2)))


@njit(cache=True, nogil=True)
def pose(
    qpos: np.ndarray, index: np.ndarray, frame: np.ndarray, i: int
) -> tuple[float, float, float]:
    a = index[i, I_QPOS]
    return frame[i, F_X0] + qpos[a], frame[i, F_Y0] + qpos[a + 1], C.wrap(qpos[a + 3])


@njit(cache=True, nogil=True)
def tick(
    qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray, index: np.ndarray, frame: np.ndarray,
    flags: np.ndarray, states: np.ndarray, commands: np.ndarray, bumped: np.ndarray,
    lim: np.ndarray, time: float, deadline: float, reach: float,
) -> int:  # fmt: skip
    """One control tick: every active robot's wheel speeds into ``ctrl``.

    Returns ``ALL_DONE`` (every controller settled; nothing written), ``OUT_OF_TIME``
    (``time`` reached ``deadline``: robots still moving get outcome TIMEOUT and stop;
    nothing written) or ``GO_ON``.
    """
    n = states.shape[0]
    for i in range(n):
        if flags[i, G_ACTIVE] == 0:
            continue
        x, y, yaw = pose(qpos, index, frame, i)
        d = index[i, I_QVEL]
        speed = math.hypot(qvel[d], qvel[d + 1])
        yaw_rate = qvel[d + 3]
        leader = index[i, I_LEADER]
        if flags[i, G_RETURNING] == 0 and (
            bumped[i] or (leader >= 0 and flags[leader, G_RETURNING] == 1)
        ):
            # Touched something, or the robot ahead will not leave: go back home.
            flags[i, G_RETURNING] = 1
            flags[i, G_OUTCOME] = _BUMPED if bumped[i] else _BLOCKED
            C.start(states[i], x, y, yaw, frame[i, F_HOME_X], frame[i, F_HOME_Y], lim)
        may_drive = flags[i, G_RETURNING] == 1 or leader < 0
        if not may_drive:
            lx, ly, _ = pose(qpos, index, frame, leader)
            gap = max(abs(lx - frame[i, F_CELL_X]), abs(ly - frame[i, F_CELL_Y]))
            may_drive = gap >= reach
        commands[i, 0], commands[i, 1] = C.command(states[i], x, y, yaw, speed, yaw_rate,
                                                   may_drive, lim)  # fmt: skip
    settled = True
    for i in range(n):
        if states[i, C.S_PHASE] != C._IDLE and states[i, C.S_PHASE] != C._DONE:
            settled = False
    if settled:
        return ALL_DONE
    if time >= deadline:
        for i in range(n):
            if states[i, C.S_PHASE] != C._IDLE and states[i, C.S_PHASE] != C._DONE:
                flags[i, G_OUTCOME] = _TIMEOUT
                C.stop(states[i])
        return OUT_OF_TIME
    for i in range(n):
        ctrl[index[i, I_LEFT]] = commands[i, 0]
        ctrl[index[i, I_RIGHT]] = commands[i, 1]
    return GO_ON
