"""One decision step's drive of every robot, compiled: ``begin`` sets the moves up,
``tick`` runs one control tick between two ``mj_step`` calls.

A tick reads the poses from the physics state, applies the backend's rules of a move
(drive back home after a bump, wait for the robot ahead to leave the target cell, the
time budget) and the waypoint law of ``mjnav.physics.controller``, and writes the wheel
commands, for every robot in one call. The Python work of a decision step is then one
call per tick instead of a pose read, a bump check and a controller call per robot
(``mjnav bench physics`` measures it). All state is in two arrays of ``DriveArrays``,
allocated once per episode, so a call passes few arguments.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numba import njit

from mjnav.physics import controller as C
from mjnav.physics.planning import Outcome

# Columns of DriveArrays.ints.
I_QPOS, I_QVEL, I_LEFT, I_RIGHT = 0, 1, 2, 3  # addresses of the base joints and actuators
I_LEADER = 4  # the robot whose cell this one enters (-1: none)
I_ACTIVE, I_RETURNING, I_OUTCOME = 5, 6, 7  # drives or holds the goal; going home; Outcome
N_INTS = 8
# Columns of DriveArrays.floats.
F_X0, F_Y0 = 0, 1  # the slide joints' origin
F_HOME_X, F_HOME_Y = 2, 3  # the robot's own cell centre (where it returns to)
F_CELL_X, F_CELL_Y = 4, 5  # the centre of the cell it enters
F_STATE = 6  # the controller's state row: F_STATE .. F_STATE + N_STATE
F_LEFT, F_RIGHT = F_STATE + C.N_STATE, F_STATE + C.N_STATE + 1  # last wheel commands
F_SLIP_LEFT, F_SLIP_RIGHT = F_RIGHT + 1, F_RIGHT + 2  # each wheel's traction this tick
N_FLOATS = F_SLIP_RIGHT + 1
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

    ints: np.ndarray
    """int64 (n, N_INTS), columns ``I_*``."""
    floats: np.ndarray
    """float64 (n, N_FLOATS), columns ``F_*``."""

    @classmethod
    def allocate(cls, qpos_adr: list[int], qvel_adr: list[int], left: list[int],
                 right: list[int], origins: list[tuple[float, float]]) -> DriveArrays:  # fmt: skip
        n = len(qpos_adr)
        ints = np.zeros((n, N_INTS), np.int64)
        ints[:, I_QPOS], ints[:, I_QVEL] = qpos_adr, qvel_adr
        ints[:, I_LEFT], ints[:, I_RIGHT] = left, right
        floats = np.zeros((n, N_FLOATS))
        floats[:, [F_X0, F_Y0]] = origins
        floats[:, F_STATE + C.S_DIRECTION] = 1.0
        floats[:, [F_SLIP_LEFT, F_SLIP_RIGHT]] = 1.0  # no slip
        return cls(ints, floats)


@njit(cache=True, nogil=True)
def pose(
    qpos: np.ndarray, ints: np.ndarray, floats: np.ndarray, i: int
) -> tuple[float, float, float]:
    a = ints[i, I_QPOS]
    return floats[i, F_X0] + qpos[a], floats[i, F_Y0] + qpos[a + 1], C.wrap(qpos[a + 3])


@njit(cache=True, nogil=True)
def begin(
    qpos: np.ndarray, ints: np.ndarray, floats: np.ndarray, plan: np.ndarray,
    lim: np.ndarray, n_rows: int, cell_size: float,
) -> None:  # fmt: skip
    """Set one decision step's moves up from ``plan``, int64 (n, 7): the robot's cell
    (row, col), the cell it enters (row, col; -1 when it stays), its leader (-1: none),
    its outcome so far, whether it has arrived (it then holds its place on the goal)."""
    for i in range(ints.shape[0]):
        r, c, tr, tc, leader, outcome, arrived = plan[i]
        home_x, home_y = (c + 0.5) * cell_size, (n_rows - r - 0.5) * cell_size
        floats[i, F_HOME_X], floats[i, F_HOME_Y] = home_x, home_y
        floats[i, F_LEFT] = floats[i, F_RIGHT] = 0.0
        ints[i, I_LEADER], ints[i, I_OUTCOME], ints[i, I_RETURNING] = leader, outcome, 0
        # A parked robot holds its place on the goal: it is a ghost to the other robots
        # and would otherwise creep on its two wheels over many steps, and its camera
        # with it.
        ints[i, I_ACTIVE] = 1 if (tr >= 0 or arrived) else 0
        x, y, yaw = pose(qpos, ints, floats, i)
        state = floats[i, F_STATE : F_STATE + C.N_STATE]
        if tr >= 0:
            cx, cy = (tc + 0.5) * cell_size, (n_rows - tr - 0.5) * cell_size
            floats[i, F_CELL_X], floats[i, F_CELL_Y] = cx, cy
            C.start(state, x, y, yaw, cx, cy, lim)
        elif arrived:
            C.start(state, x, y, yaw, home_x, home_y, lim)
        else:
            C.stop(state)


@njit(cache=True, nogil=True)
def tick(
    qpos: np.ndarray, qvel: np.ndarray, ctrl: np.ndarray, ints: np.ndarray, floats: np.ndarray,
    bumped: np.ndarray, lim: np.ndarray, time: float, deadline: float, reach: float,
) -> int:  # fmt: skip
    """One control tick: every active robot's wheel speeds into ``ctrl``, each scaled by
    its traction this tick (columns ``F_SLIP_*``; 1: no slip).

    Returns ``ALL_DONE`` (every controller settled; nothing written), ``OUT_OF_TIME``
    (``time`` reached ``deadline``: robots still moving get outcome TIMEOUT and stop;
    nothing written) or ``GO_ON``.
    """
    n = ints.shape[0]
    for i in range(n):
        if ints[i, I_ACTIVE] == 0:
            continue
        x, y, yaw = pose(qpos, ints, floats, i)
        d = ints[i, I_QVEL]
        speed = math.hypot(qvel[d], qvel[d + 1])
        yaw_rate = qvel[d + 3]
        leader = ints[i, I_LEADER]
        state = floats[i, F_STATE : F_STATE + C.N_STATE]
        if ints[i, I_RETURNING] == 0 and (
            bumped[i] or (leader >= 0 and ints[leader, I_RETURNING] == 1)
        ):
            # Touched something, or the robot ahead will not leave: go back home.
            ints[i, I_RETURNING] = 1
            ints[i, I_OUTCOME] = _BUMPED if bumped[i] else _BLOCKED
            C.start(state, x, y, yaw, floats[i, F_HOME_X], floats[i, F_HOME_Y], lim)
        may_drive = ints[i, I_RETURNING] == 1 or leader < 0
        if not may_drive:
            lx, ly, _ = pose(qpos, ints, floats, leader)
            gap = max(abs(lx - floats[i, F_CELL_X]), abs(ly - floats[i, F_CELL_Y]))
            may_drive = gap >= reach
        floats[i, F_LEFT], floats[i, F_RIGHT] = C.command(state, x, y, yaw, speed, yaw_rate,
                                                          may_drive, lim)  # fmt: skip
    settled = True
    for i in range(n):
        phase = floats[i, F_STATE + C.S_PHASE]
        if phase != C._IDLE and phase != C._DONE:
            settled = False
    if settled:
        return ALL_DONE
    if time >= deadline:
        for i in range(n):
            phase = floats[i, F_STATE + C.S_PHASE]
            if phase != C._IDLE and phase != C._DONE:
                ints[i, I_OUTCOME] = _TIMEOUT
                C.stop(floats[i, F_STATE : F_STATE + C.N_STATE])
        return OUT_OF_TIME
    for i in range(n):
        ctrl[ints[i, I_LEFT]] = floats[i, F_LEFT] * floats[i, F_SLIP_LEFT]
        ctrl[ints[i, I_RIGHT]] = floats[i, F_RIGHT] * floats[i, F_SLIP_RIGHT]
    return GO_ON
