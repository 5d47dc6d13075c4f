"""Tile classes and the egocentric (view × view) tile observation.

The view is centred on the agent and world-aligned: row 0 of the view is its
northernmost row. Cells outside the map read as WALL. Precedence on one cell:
SELF (the centre) over GOAL over AGENT over the static map, so an agent that has
arrived and waits on the goal shows as GOAL to the others (the goal is always
enterable, and hiding it would hide the target). A robot that does not see the goal
(``NavConfig.goal_seen_by``) reads its tiles off ``static_map(..., show_goal=False)``: the
goal's cell is FLOOR there, and AGENT while another robot waits on it.
"""

from __future__ import annotations

from enum import IntEnum

import numpy as np

from mjnav.world.maze import Layout


class Tile(IntEnum):
    FLOOR = 0
    WALL = 1
    GOAL = 2
    AGENT = 3
    SELF = 4


N_TILE_CLASSES = len(Tile)


def static_map(layout: Layout, view: int, show_goal: bool = True) -> np.ndarray:
    """Walls and goal as tile classes, int8, padded by ``view // 2`` WALL cells on each
    side; without ``show_goal`` the goal's cell is FLOOR."""
    pad = view // 2
    h, w = layout.shape
    tiles = np.full((h + 2 * pad, w + 2 * pad), Tile.WALL, dtype=np.int8)
    inner = np.where(layout.walls, Tile.WALL, Tile.FLOOR).astype(np.int8)
    tiles[pad : pad + h, pad : pad + w] = inner
    if show_goal:
        gr, gc = layout.goal
        tiles[gr + pad, gc + pad] = Tile.GOAL
    return tiles


def observe_tiles(
    padded: np.ndarray, positions: list[tuple[int, int]], agent: int, view: int
) -> np.ndarray:
    """The (view, view) int8 tiles of one agent, from a ``static_map`` and all agents' cells."""
    r, c = positions[agent]
    out = padded[r : r + view, c : c + view].copy()
    half = view // 2
    for j, (rj, cj) in enumerate(positions):
        if j == agent:
            continue
        dr, dc = rj - r + half, cj - c + half
        if 0 <= dr < view and 0 <= dc < view and out[dr, dc] != Tile.GOAL:
            out[dr, dc] = Tile.AGENT
    out[half, half] = Tile.SELF
    return out


def observe_tiles_batch(padded: np.ndarray, positions: np.ndarray, view: int) -> np.ndarray:
    """Tiles of every agent of B worlds: int8 (B, N, view, view).

    Args:
        padded: int8 (B, H + 2p, W + 2p) static maps, p = view // 2.
        positions: int (B, N, 2) cells.
    """
    b, n, _ = positions.shape
    windows = np.lib.stride_tricks.sliding_window_view(padded, (view, view), axis=(1, 2))
    out = windows[np.arange(b)[:, None], positions[..., 0], positions[..., 1]]
    half = view // 2
    bi = np.arange(b)
    for i in range(n):
        for j in range(n):
            if i == j:
                continue
            d = positions[:, j] - positions[:, i] + half
            seen = np.all((d >= 0) & (d < view), axis=-1)
            rows, cols = np.clip(d[:, 0], 0, view - 1), np.clip(d[:, 1], 0, view - 1)
            current = out[bi, i, rows, cols]
            mark = seen & (current != Tile.GOAL)
            out[bi[mark], i, rows[mark], cols[mark]] = Tile.AGENT
    out[:, :, half, half] = Tile.SELF
    return out
