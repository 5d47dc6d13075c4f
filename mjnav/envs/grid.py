"""The grid backend: the paper's GridWorld, moves resolved by ``mjnav.world.rules`` directly."""

from __future__ import annotations

from typing import Any

import numpy as np

from mjnav.envs.render import render_topdown
from mjnav.world.config import NavConfig
from mjnav.world.maze import Cell, Layout
from mjnav.world.rules import resolve_moves
from mjnav.world.tiles import observe_tiles, static_map


class GridBackend:
    """Executes moves with the rules and reads tiles off the map; no physics."""

    def __init__(self, config: NavConfig):
        self.config = config
        self._layout: Layout | None = None

    def reset(self, layout: Layout, rng: np.random.Generator | None = None) -> list[dict[str, Any]]:
        """Start an episode; the grid draws nothing from ``rng``."""
        self._layout = layout
        self._walls = layout.walls.tolist()
        # One map per robot: the map without the goal for those outside goal_seen_by.
        seen = static_map(layout, self.config.view)
        hidden = seen
        if self.config.goal_seen_by is not None:
            hidden = static_map(layout, self.config.view, show_goal=False)
        self._maps = [
            seen if self.config.sees_goal(i) else hidden for i in range(len(layout.starts))
        ]
        self._no_extra: list[dict[str, Any]] = [{} for _ in layout.starts]
        return self._no_extra

    def execute(
        self, positions: list[Cell], moves: list[int], arrived: list[bool]
    ) -> tuple[list[Cell], list[int], list[dict[str, Any]]]:
        assert self._layout is not None
        new, collisions = resolve_moves(positions, moves, arrived, self._walls, self._layout.goal)
        return new, collisions, self._no_extra

    def observe(self, positions: list[Cell]) -> tuple[list[np.ndarray], list[dict[str, Any]]]:
        view = self.config.view
        tiles = [observe_tiles(self._maps[i], positions, i, view) for i in range(len(positions))]
        return tiles, self._no_extra

    def render(self, positions: list[Cell]) -> np.ndarray:
        assert self._layout is not None
        return render_topdown(self._layout, positions, self.config.view)

    def close(self) -> None:
        self._layout = None

    @property
    def observation_extras(self) -> dict:
        return {}
