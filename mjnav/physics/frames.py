"""Grid cells and world metres (pure Python).

World frame: x east, y north, z up; the maze's north-west corner cell (0, 0) spans
x in [0, cell), y in [(H-1)·cell, H·cell). Yaw 0 faces east, π/2 north.
"""

from __future__ import annotations

import math

from mjnav.world.maze import MOVES, Cell


def cell_center(cell: Cell, n_rows: int, cell_size: float) -> tuple[float, float]:
    """(x, y) of the centre of ``cell`` in metres."""
    r, c = cell
    return (c + 0.5) * cell_size, (n_rows - r - 0.5) * cell_size


def cell_of(x: float, y: float, n_rows: int, cell_size: float) -> Cell:
    """The cell that contains the point (x, y) in metres."""
    return n_rows - 1 - math.floor(y / cell_size), math.floor(x / cell_size)


def neighbour(cell: Cell, move: int) -> Cell:
    dr, dc = MOVES[move]
    return cell[0] + dr, cell[1] + dc


def wrap_angle(a: float) -> float:
    """``a`` wrapped into [-π, π)."""
    return (a + math.pi) % (2 * math.pi) - math.pi
