"""Run the grid and mujoco backends side by side on the same layouts and actions."""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

import mjnav


@dataclass
class LockstepStats:
    steps: int = 0
    same_cells: int = 0
    tiles: int = 0
    tiles_right: int = 0
    outcomes: dict[str, int] = field(default_factory=dict)
    mismatches: list[str] = field(default_factory=list)

    @property
    def agreement(self) -> float:
        return self.same_cells / max(self.steps, 1)

    @property
    def perception(self) -> float:
        return self.tiles_right / max(self.tiles, 1)


def run_lockstep(
    n_layouts: int, density: float, steps: int, size: int = 15, first_seed: int = 1, **physics
) -> LockstepStats:
    """Same layout, same random moves on both backends; count agreement.

    Seeds ``first_seed``, ``first_seed + 1``, ... each give a layout and a move sequence of up to ``steps`` steps
    (fewer when every robot reaches the goal); seeds are added until ``n_layouts``
    layouts and ``n_layouts × steps`` steps have run.
    """
    stats = LockstepStats()
    grid = mjnav.parallel_env("grid", size=size, density=density, max_steps=steps)
    phys = mjnav.parallel_env("mujoco", size=size, density=density, max_steps=steps, **physics)
    seed = first_seed - 1
    while seed - first_seed + 1 < n_layouts or stats.steps < n_layouts * steps:
        seed += 1
        grid.reset(seed=seed)
        obs, _ = phys.reset(seed=seed)
        assert grid.layout == phys.layout
        rng = np.random.default_rng(seed)
        for t in range(steps):
            actions = {a: int(rng.integers(4)) for a in grid.agents}
            grid.step(actions)
            obs, _, term, trunc, info = phys.step(actions)
            stats.steps += 1
            if grid.positions == phys.positions:
                stats.same_cells += 1
            else:
                stats.mismatches.append(
                    f"seed {seed} step {t}: grid {grid.positions} mujoco {phys.positions} {[info[a]['outcome'].label for a in info]}"
                )
            for a in info:
                label = info[a]["outcome"].label
                stats.outcomes[label] = stats.outcomes.get(label, 0) + 1
                stats.tiles += obs[a]["tiles"].size
                stats.tiles_right += int((obs[a]["tiles"] == info[a]["tiles_true"]).sum())
            if not phys.agents or not grid.agents:
                break
            if grid.positions != phys.positions:
                # The worlds have diverged: count the rest of this run as disagreeing.
                stats.steps += steps - t - 1
                break
    grid.close()
    phys.close()
    return stats
