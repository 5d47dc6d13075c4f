"""The colours of the world, shared by the grid pictures, the videos and the MuJoCo scene."""

from __future__ import annotations

FLOOR_RGB = (235, 235, 230)
WALL_RGB = (60, 60, 70)
GOAL_RGB = (60, 190, 90)
#: One colour per robot, reused cyclically; the MuJoCo robots use the same ones.
AGENT_RGB: tuple[tuple[int, int, int], ...] = (
    (220, 60, 50),
    (40, 110, 220),
    (230, 160, 30),
    (150, 70, 200),
    (30, 180, 190),
    (200, 80, 150),
)


def agent_color(i: int) -> tuple[int, int, int]:
    return AGENT_RGB[i % len(AGENT_RGB)]
