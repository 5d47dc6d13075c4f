"""Evaluation of a trained team on many grid episodes at once.

``evaluate_batch`` plays the episodes on maze seeds ``seed``, ``seed + 1``, …, ``seed +
episodes - 1`` (the same mazes as ``learners.evaluation.evaluate.evaluate`` with the
PettingZoo env) in the ``batch`` copies of a ``mjnav.envs.batch.BatchGridWorld``, all
advancing together, so each decision is one batched forward pass per agent instead of
one per episode. It returns the same metrics with the same definitions. The batch stays
full: a copy whose episode ends starts the next episode not yet played
(``BatchGridWorld.reset_copies`` on its maze seed) until none is left, and only then do
copies fall idle (they step on with move 0; nothing they do is read). Every episode is
played to its end and counted once, in the order of its seed.

Each episode draws from a random stream of its own: the policy's samples (moves,
message symbols, the MLP abstractor's keep decisions; ``learners.networks.noise.
RowNoise``) from ``numpy.random.default_rng([base, s])`` for the episode on maze seed
``s``, where ``base`` is one draw from ``generator``; a ``random`` mask's draws from a
second such stream whose base is drawn from ``mask_generator``. What an episode does
then depends on its seed and the two bases alone, not on which episodes share its
batch nor on how many, and the results are the same for every ``batch``
(``tests/learners/evaluation/test_full_batch.py``), as far as torch computes a row of
a forward pass the same whatever the rows beside it: a pass of another size may round
differently (the paper's policy, in a pass of one row, by about 1e-6 in its logits),
which changes a sampled decision only when a draw falls that close to its threshold.
An evaluation of the first M of N episodes plays those M as the N-episode one does.

Two test-time interventions on the channel measure what the messages are worth
(``channel``): ``zero`` replaces every received message with all-zero bits (what a
receiver reads on an episode's first step), ``shuffle`` gives each copy, at every step,
the messages another episode received at the same step of its own
(``ChannelIntervention``): messages with the channel's own statistics, carrying nothing
about this episode, and never the copy's own. ``zero`` is the same for every ``batch``;
``shuffle`` is not: which episode gives its messages depends on which episodes are in
the batch together (its draws come from ``rng``), so a shuffled evaluation is
reproducible for a given ``batch`` only. A ``recorder`` sees every decision step
(``StepRecord``); ``learners.evaluation.probes`` builds the channel's mutual information
and the abstraction statistics on it.

Two test-time controls on the MLP abstractor's mask measure what it is worth (``mask``,
``learners.networks.random_masks.MASK_MODES``): ``all`` keeps every node and edge of the
view graph, ``random`` replaces each view's sampled mask by a random one of the same
size (drawn from each episode's mask stream). ``keep_rates`` (``KeepRates``) measures
what the masks kept.

``evaluate_chunked`` plays an evaluation as ``mjnav run`` did before the batch was kept
full (episode k in copy k of chunks of ``chunk`` copies, a finished copy idle until its
chunk is done, every sample from the one ``generator``): the results in ``results/``
made that way replay with it (``results/check_policy_files.py``).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Sequence
from contextlib import nullcontext
from dataclasses import dataclass

import numpy as np
import torch
from torch import nn

from learners.evaluation.metrics import METRICS, Estimate, batch_episode_metrics, estimate
from learners.evaluation.stats import derangement
from learners.networks.noise import Noise, RowNoise
from learners.networks.policy import PolicyOutput, set_greedy
from learners.networks.random_masks import KeepRates, mask_controls, set_mask_mode
from learners.networks.team import TeamCarry, choose_moves, sent_bits
from mjnav.envs.batch import BatchGridWorld, BatchObs
from mjnav.world.config import NavConfig

CHANNEL_INTERVENTIONS = ("intact", "zero", "shuffle")


@dataclass(frozen=True)
class StepRecord:
    """One decision step of the copies playing an episode (not idle)."""

    live: np.ndarray
    """int (L,) the copies playing (indices into the batch's copies)."""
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
    episodes: np.ndarray
    """int (L,) each copy's episode, by its maze seed: the samples of one episode are not
    independent (``learners.evaluation.stats.block_permutation_null``)."""


def check_channel(channel: str) -> None:
    if channel not in CHANNEL_INTERVENTIONS:
        raise ValueError(f"channel={channel!r} is invalid: expected one of {CHANNEL_INTERVENTIONS}")


class ChannelIntervention:
    """The test-time intervention on the received messages of one evaluation
    (``CHANNEL_INTERVENTIONS``; module docstring).

    ``shuffle``: at each decision step the copies playing the same step of their
    episodes read each other's messages along a random cycle (``derangement``, drawn
    from ``rng``), so none reads its own. A copy alone at its step reads the messages
    that a random other episode of this evaluation received at that step (at an
    earlier decision step of the evaluation), or at any step when no other episode
    reached it; with no other episode's messages yet (the first episode, with one copy),
    the all-zero bits of an episode's first step. Step 0's messages (the env's all-zero
    start) are never drawn from. One object serves a whole evaluation, its decision
    steps in order.
    """

    def __init__(self, channel: str, rng: np.random.Generator | None = None) -> None:
        check_channel(channel)
        if channel == "shuffle" and rng is None:
            raise ValueError("channel='shuffle' needs a numpy Generator (rng)")
        self.channel = channel
        self.rng = rng
        self._by_step: dict[int, list[tuple[np.ndarray, np.ndarray]]] = {}
        """step -> [(episode ids, their received messages)] kept for lone copies."""

    def __call__(self, obs: BatchObs, episodes: np.ndarray, steps: np.ndarray) -> BatchObs:
        """``obs`` of the copies playing episodes ``episodes`` (ids, e.g. their seeds),
        ``steps`` decision steps into them, with the intervention applied."""
        if self.channel == "intact" or obs.messages is None:
            return obs
        if self.channel == "zero":
            return dataclasses.replace(obs, messages=np.zeros_like(obs.messages))
        assert self.rng is not None
        received = obs.messages
        out = received.copy()
        for step in np.unique(steps):
            rows = np.flatnonzero(steps == step)
            if len(rows) >= 2:
                out[rows] = received[rows[derangement(len(rows), self.rng)]]
            else:
                out[rows[0]] = self._other(int(step), int(episodes[rows[0]]), received[rows[0]])
            if step > 0:  # kept after the draw: a copy never reads what it received
                self._keep(int(step), episodes[rows], received[rows])
        return dataclasses.replace(obs, messages=out)

    def _keep(self, step: int, episodes: np.ndarray, messages: np.ndarray) -> None:
        self._by_step.setdefault(step, []).append((episodes.copy(), messages.copy()))

    def _kept(self, step: int) -> list[tuple[np.ndarray, np.ndarray]]:
        """What was kept at ``step``, joined into one entry (the same rows, in order)."""
        kept = self._by_step.get(step, [])
        if len(kept) > 1:
            kept[:] = [(np.concatenate([i for i, _ in kept]), np.concatenate([m for _, m in kept]))]
        return kept

    def _other(self, step: int, episode: int, own: np.ndarray) -> np.ndarray:
        """Another episode's messages for a copy alone at its step (class docstring)."""
        if step == 0:
            return own  # the all-zero start, the same in every episode
        found = self._draw(self._kept(step), episode)
        if found is None:
            anywhere = [k for s in sorted(self._by_step) for k in self._kept(s)]
            found = self._draw(anywhere, episode)
        return np.zeros_like(own) if found is None else found

    def _draw(self, kept: list[tuple[np.ndarray, np.ndarray]], episode: int) -> np.ndarray | None:
        """The messages of a random row of ``kept`` from another episode than ``episode``
        (None when there is none)."""
        assert self.rng is not None
        if not kept:
            return None
        others = np.flatnonzero(np.concatenate([ids for ids, _ in kept]) != episode)
        if not len(others):
            return None
        return np.concatenate([m for _, m in kept])[others[self.rng.integers(len(others))]]


def stream_base(generator: torch.Generator | None) -> int:
    """The base of an evaluation's per-episode streams: one draw from ``generator``
    (torch's global generator when None)."""
    return int(torch.randint(0, 2**62, (), generator=generator))


def episode_stream(base: int, maze_seed: int) -> np.random.Generator:
    """The random stream of the episode on ``maze_seed`` (module docstring)."""
    return np.random.default_rng([base, maze_seed])


@torch.no_grad()
def play_episodes(
    policies: nn.ModuleList | Sequence[nn.Module],
    config: NavConfig,
    seeds: Sequence[int],
    batch: int,
    greedy: bool,
    policy_base: int,
    mask_base: int | None = None,
    intervention: ChannelIntervention | None = None,
    recorder: Callable[[StepRecord], None] | None = None,
) -> list[dict[str, float]]:
    """One episode per maze seed of ``seeds``, ``batch`` at a time with the batch kept
    full (module docstring); per-episode metrics as in ``learners.evaluation.evaluate``,
    in the order of ``seeds``.

    ``greedy`` takes the most likely moves, message symbols and abstractions; otherwise
    all three are sampled, as in training (``learners.networks.policy.set_greedy``), each
    episode from ``episode_stream(policy_base, seed)``; a ``random`` mask draws from
    ``episode_stream(mask_base, seed)``. ``intervention``: what is done to the received
    messages (None: nothing).
    """
    if batch < 1:
        raise ValueError(f"batch must be at least 1, got {batch}")
    altered = intervention is not None and intervention.channel != "intact"
    set_greedy(policies, greedy)
    controls = mask_controls(policies) if mask_base is not None else []
    maze = np.asarray(seeds, dtype=np.int64)
    copies = min(batch, len(maze))
    world = BatchGridWorld(config, copies)
    obs = world.reset(maze[:copies].tolist())
    n = config.n_agents
    playing = np.arange(copies)  # the episode (index into seeds) each copy plays, -1: idle
    started = copies
    noise = [episode_stream(policy_base, int(s)) for s in maze[:copies]]
    masks = [episode_stream(mask_base, int(s)) for s in maze[:copies]] if controls else []
    team = TeamCarry.start(policies, copies)
    returns = np.zeros((copies, n))
    collisions = np.zeros(copies)
    moves = np.zeros((copies, n), np.int64)
    bits = np.zeros((copies, n, config.comm_bits), np.uint8) if config.comm_bits else None
    rows: list[dict[str, float] | None] = [None] * len(maze)
    while (live := np.flatnonzero(playing >= 0)).size:
        full = live.size == copies
        index = torch.from_numpy(live)
        # Only the copies playing an episode are evaluated; idle ones step with move 0
        # and zero bits, and what they do is never read.
        carry = dataclasses.replace(team) if full else team.take(index)
        seen = obs if full else obs.take(live)
        episodes = maze[playing[live]]
        if altered:
            assert intervention is not None
            seen = intervention(seen, episodes, world.steps[live])
            carry.sent = None  # the policies read the altered messages as they are
        rows_noise = RowNoise([noise[b] for b in live])
        if controls:
            mask_noise = RowNoise([masks[b] for b in live])
            for control in controls:
                control.generator = mask_noise
        outputs = _decide(
            policies, carry, seen, world, live, episodes, moves, bits, greedy, rows_noise, recorder
        )
        step = world.step(moves, bits)
        returns += step.rewards
        collisions += step.collisions.sum(axis=1)
        ended = [int(b) for b in step.done if playing[b] >= 0]
        for b in ended:
            rows[playing[b]] = batch_episode_metrics(step, b, returns[b], collisions[b])
        team.advance(
            outputs,
            moves,
            step.terminated | step.truncated,
            step.reached_goal,
            None if full else index,
        )
        returns[step.done] = 0.0
        collisions[step.done] = 0.0
        obs = step.obs
        restart = ended[: len(maze) - started]  # the next episodes, in copy order
        for b in ended[len(restart) :]:
            playing[b] = -1
        if restart:
            playing[restart] = np.arange(started, started + len(restart))
            started += len(restart)
            for b in restart:
                noise[b] = episode_stream(policy_base, int(maze[playing[b]]))
                if controls:
                    masks[b] = episode_stream(mask_base, int(maze[playing[b]]))
            _replace(obs, restart, world.reset_copies(restart, maze[playing[restart]].tolist()))
    return rows  # type: ignore[return-value]


def _decide(
    policies: nn.ModuleList | Sequence[nn.Module],
    carry: TeamCarry,
    seen: BatchObs,
    world: BatchGridWorld,
    live: np.ndarray,
    episodes: np.ndarray,
    moves: np.ndarray,
    bits: np.ndarray | None,
    greedy: bool,
    noise: Noise,
    recorder: Callable[[StepRecord], None] | None,
) -> list[PolicyOutput]:
    """The team's decision for the ``live`` copies (what ``seen`` holds): their moves and
    sent bits written into ``moves`` and ``bits`` (every other copy 0), the step handed
    to ``recorder``; returns the policies' outputs."""
    outputs = carry.act(policies, seen, world.config.size, noise)
    moves[:] = 0
    moves[live] = choose_moves(outputs, greedy, noise).numpy()
    if bits is not None:
        bits[:] = 0
        bits[live] = sent_bits(outputs)
    if recorder is not None:
        recorder(
            StepRecord(
                live,
                seen,
                outputs,
                moves[live].copy(),
                world.positions[live].copy(),
                world.goals[live].copy(),
                carry.arrived.copy(),
                world.steps[live].copy(),
                episodes,
            )
        )
    return outputs


def _replace(obs: BatchObs, copies: list[int], fresh: BatchObs) -> None:
    """Put ``fresh``, the observations of ``copies``, into ``obs``."""
    obs.put(np.asarray(copies, dtype=np.int64), fresh)


def evaluate_batch(
    policies: nn.ModuleList | Sequence[nn.Module],
    config: NavConfig,
    episodes: int,
    seed: int = 0,
    greedy: bool = False,
    generator: torch.Generator | None = None,
    batch: int = 256,
    channel: str = "intact",
    rng: np.random.Generator | None = None,
    recorder: Callable[[StepRecord], None] | None = None,
    mask: str = "sampled",
    mask_generator: torch.Generator | None = None,
    keep_rates: KeepRates | None = None,
) -> dict[str, Estimate]:
    """Estimates of every metric in ``METRICS`` over ``episodes`` seeded grid episodes
    (maze seeds ``seed`` on), ``batch`` copies at once (module docstring).

    ``generator`` seeds the episodes' streams of the policy's samples, ``mask_generator``
    those of a ``random`` mask (one draw from each; torch's global generator when None).
    ``channel`` (``CHANNEL_INTERVENTIONS``) and ``rng``: the intervention on received
    messages (``ChannelIntervention``); a shuffle draws from ``rng`` (a fresh
    ``numpy.random.default_rng(seed)`` when None). ``recorder`` as in ``play_episodes``.
    ``mask`` (``MASK_MODES``): the abstractor's mask (module docstring); ``keep_rates``
    counts what the masks keep.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    if batch < 1:
        raise ValueError(f"batch must be at least 1, got {batch}")
    check_channel(channel)
    if channel == "shuffle" and rng is None:
        rng = np.random.default_rng(seed)
    intervention = ChannelIntervention(channel, rng)
    set_mask_mode(policies, mask)
    policy_base = stream_base(generator)
    mask_base = None if mask == "sampled" else stream_base(mask_generator)
    for p in policies:
        p.eval()
    seeds = list(range(seed, seed + episodes))
    try:
        with keep_rates.watching(policies) if keep_rates is not None else nullcontext():
            rows = play_episodes(
                policies,
                config,
                seeds,
                batch,
                greedy,
                policy_base,
                mask_base,
                intervention,
                recorder,
            )
    finally:
        set_mask_mode(policies, "sampled")
    return {m: estimate(r[m] for r in rows) for m in METRICS}


@torch.no_grad()
def play_chunk(
    policies: nn.ModuleList | Sequence[nn.Module],
    config: NavConfig,
    seeds: Sequence[int],
    greedy: bool,
    generator: torch.Generator | None,
    intervention: ChannelIntervention | None = None,
    recorder: Callable[[StepRecord], None] | None = None,
) -> list[dict[str, float]]:
    """One episode per seed, all at once, for ``evaluate_chunked``; per-episode metrics as
    in ``learners.evaluation.evaluate``.

    ``greedy`` takes the most likely moves, message symbols and abstractions; otherwise
    all three are sampled, as in training (``learners.networks.policy.set_greedy``).
    ``intervention``: what is done to the received messages (None: nothing).
    """
    altered = intervention is not None and intervention.channel != "intact"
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
    episodes = np.asarray(seeds)  # each copy's episode, by its maze seed
    while pending.any():
        live = np.flatnonzero(pending)
        # Only the copies still in their first episode are evaluated; the others step
        # with move 0 and zero bits, and what they do is never read.
        index = torch.from_numpy(live)
        carry = team.take(index)
        seen = obs.take(live)
        if altered:
            assert intervention is not None
            seen = intervention(seen, episodes[live], world.steps[live])
            carry.sent = None  # the policies read the altered messages as they are
        outputs = _decide(
            policies,
            carry,
            seen,
            world,
            live,
            episodes[live],
            moves,
            bits,
            greedy,
            generator,
            recorder,
        )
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


def evaluate_chunked(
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
    mask: str = "sampled",
    mask_generator: torch.Generator | None = None,
    keep_rates: KeepRates | None = None,
) -> dict[str, Estimate]:
    """``evaluate_batch`` as the evaluations committed before it kept its batch full
    played it (module docstring): episode k on maze seed ``seed + k`` in copy k of chunks
    of ``chunk`` copies, a copy idle from the end of its first episode until the chunk's
    slowest one is done, every sample drawn from ``generator`` and a ``random`` mask's
    from ``mask_generator``.

    ``channel`` (``CHANNEL_INTERVENTIONS``) and ``rng``: the intervention on received
    messages (``ChannelIntervention``); a shuffle draws from ``rng`` (a fresh
    ``numpy.random.default_rng(seed)`` when None). ``recorder`` as in ``play_chunk``.
    ``mask`` (``MASK_MODES``) and ``mask_generator``: the abstractor's mask (module
    docstring); ``keep_rates`` counts what the masks keep.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    check_channel(channel)
    if channel == "shuffle" and rng is None:
        rng = np.random.default_rng(seed)
    intervention = ChannelIntervention(channel, rng)
    set_mask_mode(policies, mask, mask_generator)
    for p in policies:
        p.eval()
    rows: list[dict[str, float]] = []
    try:
        with keep_rates.watching(policies) if keep_rates is not None else nullcontext():
            for start in range(0, episodes, chunk):
                seeds = list(range(seed + start, seed + min(start + chunk, episodes)))
                rows += play_chunk(
                    policies, config, seeds, greedy, generator, intervention, recorder
                )
    finally:
        set_mask_mode(policies, "sampled")
    return {m: estimate(r[m] for r in rows) for m in METRICS}
