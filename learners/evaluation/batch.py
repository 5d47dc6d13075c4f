"""Evaluation of a trained team on many grid episodes at once.

``evaluate_batch`` plays episode k with seed ``seed + k`` in copy k of a
``mjnav.envs.batch.BatchGridWorld`` (the same mazes as ``learners.evaluation.evaluate.evaluate`` with
the PettingZoo env), all copies advancing together, so each decision is one batched
forward pass per agent instead of one per episode. It returns the same metrics with
the same definitions. Only each copy's first episode counts: the policy runs on the
copies still in it, and a copy that has finished steps on with move 0 (it resets
itself; nothing it does is read) until the slowest copy is done. Episodes go in
chunks of ``chunk`` copies to bound memory.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import torch
from torch import nn

from learners.evaluation.metrics import METRICS, Estimate, batch_episode_metrics, estimate
from learners.networks.policy import set_greedy
from learners.networks.team import TeamCarry, choose_moves, sent_bits
from mjnav.envs.batch import BatchGridWorld
from mjnav.world.config import NavConfig


@torch.no_grad()
def play_chunk(
    policies: nn.ModuleList | Sequence[nn.Module],
    config: NavConfig,
    seeds: Sequence[int],
    greedy: bool,
    generator: torch.Generator | None,
) -> list[dict[str, float]]:
    """One episode per seed, all at once; per-episode metrics as in ``learners.evaluation.evaluate``.

    ``greedy`` takes the most likely moves, message symbols and abstractions; otherwise
    all three are sampled, as in training (``learners.networks.policy.set_greedy``).
    """
    set_greedy(policies, greedy)
    world = BatchGridWorld(config, len(seeds))
    obs = world.reset(list(seeds))
    n, copies = config.n_agents, len(seeds)
    team = TeamCarry.start(policies, copies)
    returns = np.zeros((copies, n))
    collisions = np.zeros(copies)
    moves = np.zeros((copies, n), np.int64)
    bits = np.zeros((copies, n, config.comm_bits), np.uint8) if config.comm_bits else None
    rows: list[dict[str, float] | None] = [None] * copies
    pending = np.ones(copies, bool)  # still in the first episode
    while pending.any():
        live = np.flatnonzero(pending)
        # Only the copies still in their first episode are evaluated; the others step
        # with move 0 and zero bits, and what they do is never read.
        index = torch.from_numpy(live)
        outputs = team.take(index).act(policies, obs.take(live), config.size, generator)
        moves[:] = 0
        moves[live] = choose_moves(outputs, greedy, generator).numpy()
        if bits is not None:
            bits[:] = 0
            bits[live] = sent_bits(outputs)
        step = world.step(moves, bits)
        returns += step.rewards
        collisions += step.collisions.sum(axis=1)
        for b in step.done:
            if pending[b]:
                rows[b] = batch_episode_metrics(step, int(b), returns[b], collisions[b])
                pending[b] = False
        team.advance(outputs, moves, step.terminated | step.truncated, step.reached_goal, index)
        returns[step.done] = 0.0
        collisions[step.done] = 0.0
        obs = step.obs
    return rows  # type: ignore[return-value]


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
