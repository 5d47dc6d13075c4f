"""Evaluation of a trained team on many grid episodes at once.

``evaluate_batch`` plays episode k with seed ``seed + k`` in copy k of a
``mjnav.batch.BatchGridWorld`` (the same mazes as ``learners.evaluate.evaluate`` with
the PettingZoo env), all copies advancing together, so each decision is one batched
forward pass per agent instead of one per episode. It returns the same metrics with
the same definitions. Only each copy's first episode counts; a copy that has finished
keeps stepping (it resets itself) until the slowest copy is done, and its later
episodes are ignored. Episodes go in chunks of ``chunk`` copies to bound memory.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from learners.acting import team_step
from learners.evaluate import METRICS, Estimate, estimate, spl
from learners.policy import sample_moves
from mjnav.batch import BatchGridWorld
from mjnav.config import NavConfig


@torch.no_grad()
def play_chunk(
    policies: nn.ModuleList | Sequence[nn.Module],
    config: NavConfig,
    seeds: Sequence[int],
    greedy: bool,
    generator: torch.Generator | None,
) -> list[dict[str, float]]:
    """One episode per seed, all at once; per-episode metrics as in ``learners.evaluate``."""
    world = BatchGridWorld(config, len(seeds))
    obs = world.reset(list(seeds))
    n = config.n_agents
    hidden = [p.initial_state(len(seeds)) for p in policies]
    sent = None
    arrived = np.zeros((len(seeds), n), bool)
    returns = np.zeros((len(seeds), n))
    collisions = np.zeros(len(seeds))
    rows: list[dict[str, float] | None] = [None] * len(seeds)
    while any(r is None for r in rows):
        outputs = team_step(policies, obs, hidden, sent, config.size, generator, arrived)
        if greedy:
            moves = torch.stack([o.move_logits.argmax(-1) for o in outputs], 1)
        else:
            moves = torch.stack([sample_moves(o.move_logits, generator) for o in outputs], 1)
        bits = None
        if outputs[0].message_bits is not None:
            bits = torch.stack([o.message_bits for o in outputs], 1).numpy().astype(np.uint8)
        step = world.step(moves.numpy(), bits)
        returns += step.rewards
        collisions += step.collisions.sum(axis=1)
        for b in step.done:
            if rows[b] is None:
                rows[b] = _episode_row(step, int(b), returns[b], collisions[b])
        ended = step.terminated | step.truncated
        arrived = step.reached_goal & ~ended[:, None]
        alive = torch.from_numpy(~ended).float()[:, None]
        hidden = [None if o.hidden is None else o.hidden * alive for o in outputs]
        sent = None if bits is None else [o.message_bits * alive for o in outputs]
        returns[step.done] = 0.0
        collisions[step.done] = 0.0
        obs = step.obs
    return rows  # type: ignore[return-value]


def _episode_row(step, b: int, returns: np.ndarray, collisions: float) -> dict[str, float]:
    reached = step.reached_goal[b]
    spls = [spl(bool(r), int(s), int(p)) for r, s, p in
            zip(reached, step.shortest_path[b], step.path_length[b], strict=True)]  # fmt: skip
    return {
        "reward": float(returns.mean()),
        "timeout": float(step.truncated[b]),
        "team_success": float(reached.all()),
        "agent_success": float(reached.mean()),
        "episode_length": float(step.episode_steps[b]),
        "spl": float(np.mean(spls)),
        "collisions": float(collisions),
    }


def evaluate_batch(
    policies: nn.ModuleList | Sequence[nn.Module],
    config: NavConfig,
    episodes: int,
    seed: int = 0,
    greedy: bool = False,
    generator: torch.Generator | None = None,
    chunk: int = 256,
) -> dict[str, Estimate]:
    """Estimates of every metric in ``METRICS`` over ``episodes`` seeded grid episodes."""
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    for p in policies:
        p.eval()
    rows: list[dict[str, float]] = []
    for start in range(0, episodes, chunk):
        seeds = range(seed + start, seed + min(start + chunk, episodes))
        rows += play_chunk(policies, config, list(seeds), greedy, generator)
    return {m: estimate(r[m] for r in rows) for m in METRICS}
