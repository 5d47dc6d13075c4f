"""Evaluation of a trained team on many grid episodes at once.

``evaluate_batch`` plays episode k with seed ``seed + k`` in copy k of a
``mjnav.batch.BatchGridWorld`` (the same mazes as ``learners.evaluate.evaluate`` with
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

from learners.acting import team_step
from learners.evaluate import METRICS, Estimate, estimate, spl
from learners.policy import sample_moves, set_greedy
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
    """One episode per seed, all at once; per-episode metrics as in ``learners.evaluate``.

    ``greedy`` takes the most likely moves, message symbols and abstractions; otherwise
    all three are sampled, as in training (``learners.policy.set_greedy``).
    """
    set_greedy(policies, greedy)
    world = BatchGridWorld(config, len(seeds))
    obs = world.reset(list(seeds))
    n, copies = config.n_agents, len(seeds)
    hidden = [p.initial_state(copies) for p in policies]
    sent: list[torch.Tensor] | None = None
    arrived = np.zeros((copies, n), bool)
    returns = np.zeros((copies, n))
    collisions = np.zeros(copies)
    moves = np.zeros((copies, n), np.int64)
    last_moves = np.full((copies, n), -1)
    bits = np.zeros((copies, n, config.comm_bits), np.uint8) if config.comm_bits else None
    rows: list[dict[str, float] | None] = [None] * copies
    pending = np.ones(copies, bool)  # still in the first episode
    while pending.any():
        live = np.flatnonzero(pending)
        # Only the copies still in their first episode are evaluated; the others step
        # with move 0 and zero bits, and what they do is never read.
        index = torch.from_numpy(live)
        outputs = team_step(
            policies, obs.take(live), [None if h is None else h[index] for h in hidden],
            None if sent is None else [s[index] for s in sent], config.size, generator,
            arrived[live], last_moves[live],
        )  # fmt: skip
        if greedy:
            chosen = torch.stack([o.move_logits.argmax(-1) for o in outputs], 1)
        else:
            chosen = torch.stack([sample_moves(o.move_logits, generator) for o in outputs], 1)
        moves[:] = 0
        moves[live] = chosen.numpy()
        if bits is not None:
            bits[:] = 0
            sent_now = [o.message_bits for o in outputs]
            bits[live] = torch.stack(sent_now, 1).numpy().astype(np.uint8)
        step = world.step(moves, bits)
        returns += step.rewards
        collisions += step.collisions.sum(axis=1)
        for b in step.done:
            if pending[b]:
                rows[b] = _episode_row(step, int(b), returns[b], collisions[b])
                pending[b] = False
        ended = step.terminated | step.truncated
        arrived = step.reached_goal & ~ended[:, None]
        last_moves = np.where(ended[:, None], -1, moves)
        for i, o in enumerate(outputs):
            if o.hidden is not None:
                hidden[i][index] = o.hidden
        if bits is not None:
            if sent is None:
                sent = [torch.zeros(copies, config.comm_bits) for _ in range(n)]
            for i, o in enumerate(outputs):
                sent[i][index] = o.message_bits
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
