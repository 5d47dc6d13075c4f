"""Merging wall cells into few axis-aligned boxes (pure numpy, no MuJoCo).

Fewer wall geoms mean fewer bounding volumes for MuJoCo's collision broad phase and
fewer draw calls per camera frame. ``merge_wall_boxes`` covers the wall cells of a
layout exactly with disjoint rectangles; ``mjnav.physics.arena`` turns them into box
geoms.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class CellBox(NamedTuple):
    """A rectangle of cells: rows ``row0 <= r < row1``, columns ``col0 <= c < col1``."""

    row0: int
    col0: int
    row1: int
    col1: int

    @property
    def n_cells(self) -> int:
        return (self.row1 - self.row0) * (self.col1 - self.col0)


def merge_wall_boxes(walls: np.ndarray) -> list[CellBox]:
    """Disjoint rectangles whose union is exactly the True cells of ``walls`` (H, W).

    Greedy in reading order: from the first uncovered wall cell, grow a run to the east
    as far as walls go, then grow that run south while every cell under it is an
    uncovered wall. Not minimal in general, but a maze border comes out as 4 boxes.
    """
    walls = np.asarray(walls, dtype=bool)
    if walls.ndim != 2:
        raise ValueError(f"walls must be a 2-D array, got shape {walls.shape}")
    free = walls.copy()  # wall cells not yet covered by a box
    h, w = free.shape
    boxes: list[CellBox] = []
    for r in range(h):
        for c in range(w):
            if not free[r, c]:
                continue
            c1 = c + 1
            while c1 < w and free[r, c1]:
                c1 += 1
            r1 = r + 1
            while r1 < h and free[r1, c:c1].all():
                r1 += 1
            free[r:r1, c:c1] = False
            boxes.append(CellBox(r, c, r1, c1))
    return boxes


def paint_boxes(boxes: list[CellBox], shape: tuple[int, int]) -> np.ndarray:
    """Int (H, W): how many boxes cover each cell (the inverse of ``merge_wall_boxes``)."""
    count = np.zeros(shape, dtype=np.int32)
    for b in boxes:
        count[b.row0 : b.row1, b.col0 : b.col1] += 1
    return count
