"""Sim-to-grid transfer: what changes when a grid-trained policy drives in physics.

``TransferObserver`` adds two per-episode metrics to ``learners.evaluation.evaluate``:

- ``perception_accuracy``: the fraction of observed tiles equal to the simulator's
  ground truth (``info["tiles_true"]``), over every agent and step;
- ``rule_agreement``: the fraction of steps whose resulting cells are exactly what
  the grid rules (``mjnav.world.rules.resolve_moves`` on the true map) give for the same
  cells and moves before the step.

On the grid backend both are 1 by construction.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from mjnav.envs.env import CoopNavEnv
from mjnav.world.rules import resolve_moves


class TransferObserver:
    def __init__(self) -> None:
        self.tiles_equal = 0
        self.tiles_total = 0
        self.steps_agree = 0
        self.steps_total = 0

    def on_reset(self, env: CoopNavEnv, obs: dict, infos: dict) -> None:
        self._before = (env.positions, env.arrived)
        self._count_tiles(obs, infos)

    def on_step(self, env: CoopNavEnv, actions: dict, obs: dict, infos: dict) -> None:
        positions, arrived = self._before
        moves = [int(_move(actions[a])) for a in env.possible_agents]
        layout = env.layout
        assert layout is not None
        expected, _ = resolve_moves(positions, moves, arrived, layout.walls, layout.goal)
        self.steps_agree += int(expected == env.positions)
        self.steps_total += 1
        self._count_tiles(obs, infos)
        self._before = (env.positions, env.arrived)

    def _count_tiles(self, obs: dict, infos: dict) -> None:
        for agent, info in infos.items():
            truth = info.get("tiles_true")
            if truth is None:  # the grid backend observes the truth itself
                truth = obs[agent]["tiles"]
            self.tiles_equal += int(np.sum(obs[agent]["tiles"] == truth))
            self.tiles_total += int(np.size(truth))

    def metrics(self) -> dict[str, float]:
        return {
            "perception_accuracy": self.tiles_equal / max(self.tiles_total, 1),
            "rule_agreement": self.steps_agree / max(self.steps_total, 1),
        }


def _move(action: Any) -> int:
    return action["move"] if isinstance(action, dict) else int(action)
