"""The movement rules of the navigation world, shared by every backend.

One decision step moves every agent that has not yet arrived at the goal by at most
one cell, simultaneously:

1. An agent that has arrived stays on the goal; its move is ignored.
2. A move into a wall (or off the map) leaves the agent in place: one collision.
3. Two moving agents that target the same cell both stay: one collision each. The
   goal is exempt, since any number of agents may share it.
4. A move into a cell held by another agent succeeds only if that agent leaves it in
   the same step (moving into a vacated cell is allowed). Chains are followed to
   their end; a closed chain (two agents swapping cells, or a rotation of four or
   more) can never vacate a cell first, so everyone in it stays: one collision each.
   An agent that stays because the cell ahead is still held counts one collision.
   The goal is again exempt: moving onto it is never blocked by an agent there.

Each agent counts at most one collision per step. The rule set is what a robot can
execute physically: a follower waits for its leader to leave the cell, and no two
robots ever need to pass through each other.

``resolve_moves`` applies the rules to one world in plain Python (fastest for a few
agents); ``resolve_moves_batch`` applies them to B worlds at once with numpy. Both are
tested to agree on every case.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from mjnav.world.maze import MOVES, Cell

_MOVE_ARRAY = np.array(MOVES, dtype=np.int64)


def resolve_moves(
    positions: Sequence[Cell],
    moves: Sequence[int],
    arrived: Sequence[bool],
    walls: np.ndarray | Sequence[Sequence[bool]],
    goal: Cell,
) -> tuple[list[Cell], list[int]]:
    """Apply one step of the rules to one world.

    Args:
        positions: each agent's cell (row, col).
        moves: each agent's move, 0 up, 1 down, 2 left, 3 right.
        arrived: whether each agent has already reached the goal (its move is ignored).
        walls: (H, W) wall grid (a bool array or nested lists, indexed ``walls[r][c]``).
        goal: the goal cell.

    Returns:
        The new cells and the collisions (0 or 1) of each agent.
    """
    n = len(positions)
    h, w = len(walls), len(walls[0])
    targets = list(positions)
    moving = [False] * n
    collided = [0] * n
    for i in range(n):
        if arrived[i]:
            continue
        dr, dc = MOVES[moves[i]]
        r, c = positions[i][0] + dr, positions[i][1] + dc
        if 0 <= r < h and 0 <= c < w and not walls[r][c]:
            targets[i] = (r, c)
            moving[i] = True
        else:
            collided[i] = 1
    for i in range(n):
        for j in range(i + 1, n):
            if moving[i] and moving[j] and targets[i] == targets[j] and targets[i] != goal:
                collided[i] = collided[j] = 1
    for i in range(n):
        if collided[i]:
            moving[i] = False
            targets[i] = positions[i]
    occupant = {p: i for i, p in enumerate(positions) if p != goal}
    clear = [moving[i] and (targets[i] == goal or targets[i] not in occupant) for i in range(n)]
    # Follow chains: i may move when the occupant of its target moves away itself.
    for _ in range(n):
        changed = False
        for i in range(n):
            if moving[i] and not clear[i] and clear[occupant[targets[i]]]:
                clear[i] = changed = True
        if not changed:
            break
    new_positions = [targets[i] if clear[i] else positions[i] for i in range(n)]
    for i in range(n):
        if moving[i] and not clear[i]:
            collided[i] = 1
    return new_positions, collided


def resolve_moves_batch(
    positions: np.ndarray,
    moves: np.ndarray,
    arrived: np.ndarray,
    walls: np.ndarray,
    goals: np.ndarray,
) -> tuple[np.ndarray, np.ndarray]:
    """Apply one step of the rules to B worlds at once.

    Args:
        positions: int (B, N, 2) cells (row, col).
        moves: int (B, N) moves in 0..3.
        arrived: bool (B, N).
        walls: bool (B, H, W).
        goals: int (B, 2).

    Returns:
        New positions, int (B, N, 2), and collisions, int8 (B, N) in {0, 1}.
    """
    b, n, _ = positions.shape
    h, w = walls.shape[1:]
    batch = np.arange(b)
    active = ~arrived
    proposed = positions + _MOVE_ARRAY[moves]
    inside = (
        (proposed[..., 0] >= 0)
        & (proposed[..., 0] < h)
        & (proposed[..., 1] >= 0)
        & (proposed[..., 1] < w)
    )
    rows = np.clip(proposed[..., 0], 0, h - 1)
    cols = np.clip(proposed[..., 1], 0, w - 1)
    blocked_wall = active & (~inside | walls[batch[:, None], rows, cols])
    moving = active & ~blocked_wall
    at_goal_target = np.all(proposed == goals[:, None, :], axis=-1)
    conflict = np.zeros((b, n), dtype=bool)
    for i in range(n):
        for j in range(i + 1, n):
            same = (
                moving[:, i]
                & moving[:, j]
                & ~at_goal_target[:, i]
                & np.all(proposed[:, i] == proposed[:, j], axis=-1)
            )
            conflict[:, i] |= same
            conflict[:, j] |= same
    moving &= ~conflict
    # holder[b, i] = index of the agent holding i's target (off the goal), or -1.
    at_goal_now = np.all(positions == goals[:, None, :], axis=-1)
    holder = np.full((b, n), -1, dtype=np.int64)
    for j in range(n):
        holds = np.all(proposed == positions[:, j : j + 1, :], axis=-1) & ~at_goal_now[:, j : j + 1]
        holds[:, j] = False
        holder[holds] = j
    clear = moving & (holder < 0)
    for _ in range(n):
        follower = moving & ~clear & (holder >= 0)
        upd = follower & np.take_along_axis(clear, np.maximum(holder, 0), axis=1)
        if not upd.any():
            break
        clear |= upd
    new_positions = np.where(clear[..., None], proposed, positions)
    collided = blocked_wall | conflict | (moving & ~clear)
    return new_positions, collided.astype(np.int8)
