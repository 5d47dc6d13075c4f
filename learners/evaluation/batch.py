"""Evaluation of a trained team on many grid episodes at once.

``evaluate_batch`` plays episode k with seed ``seed + k`` in copy k of a
``mjnav.envs.batch.BatchGridWorld`` (the same mazes as ``learners.evaluation.evaluate.evaluate`` with
the PettingZoo env), all copies advancing together, so each decision is one batched
forward pass per agent instead of one per episode. It returns the same metrics with
the same definitions. Only each copy's first episode counts: the policy runs on the
copies still in it, and a copy that has finished steps on with move 0 (it resets
itself; nothing it does is read) until the slowest copy is done. Episodes go in
chunks of ``chunk`` copies to bound memory.

Two test-time interventions on the channel measure what the messages are worth
(``channel``): ``zero`` replaces every received message with all-zero bits (what a
receiver reads on an episode's first step), ``shuffle`` gives each copy, at every step,
the messages received at that step in another episode of the chunk (a random
permutation of the copies still playing, drawn from ``rng``): messages with the
channel's own statistics, carrying nothing about this episode. A ``recorder`` sees
every decision step (``StepRecord``); ``learners.evaluation.probes`` builds the channel's
mutual information and the abstraction statistics on it.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from learners.evaluation.metrics import METRICS, Estimate, batch_episode_metrics, estimate
from learners.networks.policy import PolicyOutput, set_greedy
from learners.networks.team import TeamCarry, choose_moves, sent_bits
from mjnav.envs.batch import BatchGridWorld, BatchObs
from mjnav.world.config import NavConfig

CHANNEL_INTERVENTIONS = ("intact", "zero", "shuffle")


@dataclass(frozen=True)
class StepRecord:
    """One decision step of the copies still in their first episode."""

    live: np.ndarray
    """int (L,) the copies playing (indices into the chunk)."""
    obs: BatchObs
    """What their agents observed (after any channel intervention)."""
    outputs: list[PolicyOutput]
    """Every agent's policy output, (L, ...) each."""
    moves: np.ndarray
    """int (L, N) the moves taken."""
    positions: np.ndarray
    """int (L, N, 2) every agent's cell when it observed."""
    goals: np.ndarray
    """int (L, 2) the goal's cell."""
    arrived: np.ndarray
    """bool (L, N) agents already waiting on the goal."""
    steps: np.ndarray
    """int (L,) decision steps already taken in the episode (0: its first step, when the
    received messages are the env's all-zero start, not anyone's message)."""


def check_channel(channel: str) -> None:
    if channel not in CHANNEL_INTERVENTIONS:
        raise ValueError(f"channel={channel!r} is invalid: expected one of {CHANNEL_INTERVENTIONS}")


def intervene(obs: BatchObs, channel: str, rng: np.random.Generator | None) -> BatchObs:
    """``obs`` with its received messages zeroed or shuffled across copies (see above)."""
    if channel == "intact" or obs.messages is None:
        return obs
    if channel == "zero":
        return dataclasses.replace(obs, messages=np.zeros_like(obs.messages))
    if rng is None:
        raise ValueError("channel='shuffle' needs a numpy Generator (rng)")
    return dataclasses.replace(obs, messages=obs.messages[rng.permutation(len(obs.messages))])


@torch.no_grad()
def play_chunk(
    policies: nn.ModuleList | Sequence[nn.Module],
    config: NavConfig,
    seeds: Sequence[int],
    greedy: bool,
    generator: torch.Generator | None,
    channel: str = "intact",
    rng: np.random.Generator | None = None,
    recorder: Callable[[StepRecord], None] | None = None,
) -> list[dict[str, float]]:
    """One episode per seed, all at once; per-episode metrics as in ``learners.evaluation.evaluate``.

    ``greedy`` takes the most likely moves, message symbols and abstractions; otherwise
    all three are sampled, as in training (``learners.networks.policy.set_greedy``).
    ``channel`` and ``rng``: the intervention on received messages (module docstring).
    """
    check_channel(channel)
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
        carry = team.take(index)
        seen = obs.take(live)
        if channel != "intact":
            seen = intervene(seen, channel, rng)
            carry.sent = None  # the policies read the altered messages as they are
        outputs = carry.act(policies, seen, config.size, generator)
        moves[:] = 0
        moves[live] = choose_moves(outputs, greedy, generator).numpy()
        if bits is not None:
            bits[:] = 0
            bits[live] = sent_bits(outputs)
        if recorder is not None:
            recorder(StepRecord(live, seen, outputs, moves[live].copy(),
                                world.positions[live].copy(), world.goals[live].copy(),
                                carry.arrived.copy(), world.steps[live].copy()))  # fmt: skip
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
    channel: str = "intact",
    rng: np.random.Generator | None = None,
    recorder: Callable[[StepRecord], None] | None = None,
) -> dict[str, Estimate]:
    """Estimates of every metric in ``METRICS`` over ``episodes`` seeded grid episodes.

    ``channel``, ``rng`` and ``recorder`` as in ``play_chunk``; a shuffle draws its
    permutations from ``rng`` (a fresh ``numpy.random.default_rng(seed)`` when None).
    """
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    check_channel(channel)
    if channel == "shuffle" and rng is None:
        rng = np.random.default_rng(seed)
    for p in policies:
        p.eval()
    rows: list[dict[str, float]] = []
    for start in range(0, episodes, chunk):
        seeds = range(seed + start, seed + min(start + chunk, episodes))
        rows += play_chunk(policies, config, list(seeds), greedy, generator, channel, rng,
                           recorder)  # fmt: skip
    return {m: estimate(r[m] for r in rows) for m in METRICS}
