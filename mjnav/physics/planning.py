"""Which moves a team of robots attempts, from what the robots can know (pure Python).

Each robot knows its own cell, the tile ahead of it in its own camera's tiles, and
the target cell every other robot announces. Cells that some robot sees as WALL ahead
form a "perceived walls" grid; ``mjnav.world.rules.resolve_moves`` on that grid and the
announced targets says who drives (the same rules as the grid backend, so a correct
perception gives the same cells). A follower whose target is still held by a robot
that moves away records it as its leader and waits until it has left the cell.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from mjnav.physics.frames import neighbour
from mjnav.world.maze import Cell
from mjnav.world.rules import resolve_moves
from mjnav.world.tiles import Tile

_WALL = int(Tile.WALL)


class Outcome(IntEnum):
    """What one robot's decision step came to, as reported in ``info["outcome"]``.

    An integer, so every info entry is numeric (TorchRL's PettingZoo wrapper makes a
    tensor of each); ``label`` is its name in lower case.
    """

    NONE = 0
    """No step yet (the reset info), or a robot that drives (inside a plan)."""
    MOVED = 1
    ARRIVED = 2
    DECLINED_WALL = 3
    BLOCKED = 4
    BUMPED_RETURNED = 5
    TIMEOUT = 6

    @property
    def label(self) -> str:
        return self.name.lower()


MOVED, ARRIVED, DECLINED_WALL = Outcome.MOVED, Outcome.ARRIVED, Outcome.DECLINED_WALL
BLOCKED, BUMPED_RETURNED, TIMEOUT = Outcome.BLOCKED, Outcome.BUMPED_RETURNED, Outcome.TIMEOUT


@dataclass(frozen=True)
class MovePlan:
    """The decision of one step: who drives where, who waits for whom."""

    targets: tuple[Cell | None, ...]
    """Target cell of each robot that drives, None for those that stay."""
    leaders: tuple[int | None, ...]
    """The robot that must leave a driver's target cell before it may enter."""
    outcomes: tuple[Outcome, ...]
    """Outcome of each robot that stays (ARRIVED, DECLINED_WALL, BLOCKED); NONE for drivers."""


def wall_ahead(tiles: np.ndarray, move: int) -> bool:
    """Whether a robot's own (view, view) tiles show a wall in the cell ``move`` leads to."""
    half = tiles.shape[0] // 2
    if half == 0:
        return False  # a 1×1 view sees only itself: drive and find out by contact
    r, c = neighbour((half, half), move)
    return int(tiles[r, c]) == _WALL  # a plain int: numpy's compare with an IntEnum is slow


def plan_moves(
    positions: list[Cell],
    moves: list[int],
    arrived: list[bool],
    sees_wall: list[bool],
    shape: tuple[int, int],
    goal: Cell,
) -> MovePlan:
    """Decide one step's moves from the robots' perception and announced targets.

    Args:
        positions: each robot's cell.
        moves: each robot's requested move (0 up, 1 down, 2 left, 3 right).
        arrived: robots parked on the goal (they do not move).
        sees_wall: whether each robot sees a wall in the cell its move leads to.
        shape: (H, W) of the maze.
        goal: the goal cell (robots may share it).
    """
    n = len(positions)
    perceived = [[False] * shape[1] for _ in range(shape[0])]
    for i in range(n):
        r, c = neighbour(positions[i], moves[i])
        if not arrived[i] and sees_wall[i] and 0 <= r < shape[0] and 0 <= c < shape[1]:
            perceived[r][c] = True
    new, _ = resolve_moves(positions, moves, arrived, perceived, goal)
    holder = {p: i for i, p in enumerate(positions) if p != goal}
    targets: list[Cell | None] = []
    leaders: list[int | None] = []
    outcomes: list[Outcome] = []
    for i in range(n):
        if new[i] != positions[i]:
            targets.append(new[i])
            leader = holder.get(new[i]) if new[i] != goal else None
            leaders.append(leader)
            outcomes.append(Outcome.NONE)
            continue
        targets.append(None)
        leaders.append(None)
        if arrived[i]:
            outcomes.append(ARRIVED)
        elif sees_wall[i]:
            outcomes.append(DECLINED_WALL)
        else:
            outcomes.append(BLOCKED)
    return MovePlan(tuple(targets), tuple(leaders), tuple(outcomes))
