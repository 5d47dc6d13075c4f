"""Top-down pictures of the grid world: walls, goal, agents and each agent's view
(the grid backend's ``render``), in the colours of ``mjnav.world.colors``."""

from __future__ import annotations

from collections.abc import Sequence

import cv2
import numpy as np

from mjnav.world.colors import FLOOR_RGB, GOAL_RGB, WALL_RGB, agent_color
from mjnav.world.maze import Cell, Layout


def render_topdown(
    layout: Layout, positions: Sequence[Cell], view: int, cell_px: int = 24
) -> np.ndarray:
    """An RGB uint8 image (H*cell_px, W*cell_px, 3) of the whole map, north up."""
    h, w = layout.shape
    img = np.empty((h, w, 3), dtype=np.uint8)
    img[:] = FLOOR_RGB
    img[layout.walls] = WALL_RGB
    img[layout.goal] = GOAL_RGB
    img = np.repeat(np.repeat(img, cell_px, axis=0), cell_px, axis=1)
    half = view // 2
    for i, (r, c) in enumerate(positions):
        color = agent_color(i)
        centre = (int((c + 0.5) * cell_px), int((r + 0.5) * cell_px))
        cv2.circle(img, centre, int(cell_px * 0.35), color, thickness=-1, lineType=cv2.LINE_AA)
        top_left = ((c - half) * cell_px, (r - half) * cell_px)
        bottom_right = ((c + half + 1) * cell_px - 1, (r + half + 1) * cell_px - 1)
        cv2.rectangle(img, top_left, bottom_right, color, thickness=2)
    return img
