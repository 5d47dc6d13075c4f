"""The batch backend: B copies of the grid world stepped at once with numpy.

Same rules (``mjnav.world.rules.resolve_moves_batch``), observations, rewards and seeding
as ``mjnav.parallel_env(backend="grid")``: copy b reset with seed s draws the same
layouts and channel noise as the PettingZoo env reset with seed s, step by step and
episode after episode (a finished copy resets itself from its own generators, as
``env.reset()`` without a seed continues them).

Arrays are agent-major inside each copy: moves (B, N), messages (B, N, bits), tiles
(B, N, view, view), received messages (B, N, N-1, bits), rewards (B, N).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from mjnav.envs.spaces import goal_observations
from mjnav.world import channel
from mjnav.world.config import NavConfig
from mjnav.world.maze import N_MOVES, generate_layout
from mjnav.world.rules import resolve_moves_batch
from mjnav.world.tiles import observe_tiles_batch, static_map


@dataclass
class BatchObs:
    """Observations of every agent of every copy."""

    tiles: np.ndarray
    """int8 (B, N, view, view)."""
    messages: np.ndarray | None
    """uint8 (B, N, N-1, bits) received on the previous step; None without a channel."""
    position: np.ndarray | None
    """int16 (B, N, 2) own cells when ``observe_position`` is set, else None."""
    goal: np.ndarray | None = None
    """int16 (B, N, 2) the goal's cell, (-1, -1) for robots not told it, when
    ``goal_known_by`` names some robot, else None (``mjnav.envs.spaces``)."""

    def take(self, index: np.ndarray) -> BatchObs:
        """The observations of the copies in ``index`` (copies, not views)."""
        pick = lambda a: None if a is None else a[index].copy()  # noqa: E731
        return BatchObs(
            self.tiles[index].copy(), pick(self.messages), pick(self.position), pick(self.goal)
        )

    def put(self, index: np.ndarray, fresh: BatchObs) -> None:
        """Write ``fresh``, the observations of the copies in ``index``, into these."""
        self.tiles[index] = fresh.tiles
        for name in ("messages", "position", "goal"):
            value = getattr(fresh, name)
            if value is not None:
                getattr(self, name)[index] = value


def stack_observations(
    per_copy: Sequence[Mapping[str, Mapping[str, np.ndarray]]], agents: Sequence[str]
) -> BatchObs:
    """PettingZoo observation dicts, one per env copy, as a ``BatchObs`` (agents in
    ``agents`` order)."""

    def stacked(key: str) -> np.ndarray | None:
        if key not in per_copy[0][agents[0]]:
            return None
        return np.stack([np.stack([obs[a][key] for a in agents]) for obs in per_copy])

    tiles = stacked("tiles")
    if tiles is None:
        raise ValueError(
            f"observations of {agents[0]} have no 'tiles': {sorted(per_copy[0][agents[0]])}"
        )
    return BatchObs(tiles, stacked("messages"), stacked("position"), stacked("goal"))


@dataclass
class BatchStep:
    """What ``BatchGridWorld.step`` returns. Per-copy arrays describe the step just taken."""

    obs: BatchObs
    """Next observations; for copies that finished, the first of their new episode."""
    rewards: np.ndarray
    """float32 (B, N)."""
    terminated: np.ndarray
    """bool (B,): every agent arrived."""
    truncated: np.ndarray
    """bool (B,): the episode's horizon (``NavConfig.horizon``) reached first."""
    cells: np.ndarray
    """int (B, N, 2) cells after the step (before any reset)."""
    collisions: np.ndarray
    """int8 (B, N)."""
    reached_goal: np.ndarray
    """bool (B, N) after the step (before any reset)."""
    path_length: np.ndarray
    """int (B, N) moves that changed the cell, this episode (before any reset)."""
    shortest_path: np.ndarray
    """int (B, N) BFS start-to-goal length of this episode (before any reset)."""
    episode_steps: np.ndarray
    """int (B,) steps of the episode so far (before any reset)."""
    final_obs: BatchObs | None
    """Last observations of the copies in ``done`` (in that order), or None if none ended."""
    done: np.ndarray
    """int (K,) indices of the copies that finished and were reset."""


class BatchGridWorld:
    """B grid worlds stepped together; finished copies reset themselves."""

    def __init__(self, config: NavConfig, num_envs: int):
        if num_envs < 1:
            raise ValueError(f"num_envs must be at least 1, got {num_envs}")
        self.config = config
        self.num_envs = num_envs
        n, (h, w), pad = config.n_agents, config.size, config.view // 2
        self._pinned = config.pinned_layout
        if self._pinned is not None:
            h, w = self._pinned.shape
        self.walls = np.zeros((num_envs, h, w), dtype=bool)
        self.padded = np.zeros((num_envs, h + 2 * pad, w + 2 * pad), dtype=np.int8)
        # Robots outside goal_seen_by read their tiles off maps without the goal.
        self._blind = np.array([not config.sees_goal(i) for i in range(n)], dtype=bool)
        self._padded_blind = np.zeros_like(self.padded) if self._blind.any() else None
        #: Steps after which each copy's episode truncates (``NavConfig.horizon``).
        self.horizon = np.full(num_envs, config.max_steps, dtype=np.int64)
        self.goals = np.zeros((num_envs, 2), dtype=np.int64)
        self.positions = np.zeros((num_envs, n, 2), dtype=np.int64)
        self.arrived = np.zeros((num_envs, n), dtype=bool)
        self.steps = np.zeros(num_envs, dtype=np.int64)
        self.path_length = np.zeros((num_envs, n), dtype=np.int64)
        self.shortest = np.zeros((num_envs, n), dtype=np.int64)
        self.received = np.zeros((num_envs, n, max(n - 1, 0), config.comm_bits), dtype=np.uint8)
        self._others = channel.others(n)
        self._layout_rngs: list[np.random.Generator] = []
        self._channel_rngs: list[np.random.Generator] = []
        self._started = False

    def reset(self, seeds: int | Sequence[int] | None = None) -> BatchObs:
        """Reset every copy. An int ``s`` seeds copy b with ``s + b``; None uses fresh entropy."""
        if seeds is None or isinstance(seeds, (int, np.integer)):
            base = seeds
            seeds = [None if base is None else int(base) + b for b in range(self.num_envs)]
        seeds = list(seeds)
        if len(seeds) != self.num_envs:
            raise ValueError(f"expected {self.num_envs} seeds, got {len(seeds)}")
        self._layout_rngs, self._channel_rngs = [], []
        for seed in seeds:
            layout_rng, channel_rng = _generators(seed)
            self._layout_rngs.append(layout_rng)
            self._channel_rngs.append(channel_rng)
        for b in range(self.num_envs):
            self._reset_copy(b)
        self._started = True
        return self._observe()

    def reset_copies(self, copies: Sequence[int], seeds: Sequence[int]) -> BatchObs:
        """Reset copy ``copies[k]`` with seed ``seeds[k]``, as ``reset`` seeds a copy (the
        same episodes from there on), the other copies untouched; the observations of
        ``copies``, in that order."""
        if not self._started:
            raise ValueError("reset_copies() called before reset()")
        index = np.asarray(copies, dtype=np.int64)
        if index.shape != (len(seeds),):
            raise ValueError(f"expected one seed per copy, got {len(seeds)} for {index.shape}")
        if len(index) and (index.min() < 0 or index.max() >= self.num_envs):
            raise ValueError(f"copies must lie in 0..{self.num_envs - 1}, got {index.tolist()}")
        for b, seed in zip(index.tolist(), seeds, strict=True):
            self._layout_rngs[b], self._channel_rngs[b] = _generators(seed)
            self._reset_copy(b)
        return self._observe(index)

    def _reset_copy(self, b: int) -> None:
        cfg = self.config
        layout = self._pinned or generate_layout(
            cfg.size,
            cfg.density,
            cfg.n_agents,
            self._layout_rngs[b],
            cfg.max_layout_tries,
            cfg.goal_cells,
        )
        self.walls[b] = layout.walls
        self.padded[b] = static_map(layout, cfg.view)
        if self._padded_blind is not None:
            self._padded_blind[b] = static_map(layout, cfg.view, show_goal=False)
        self.goals[b] = layout.goal
        self.positions[b] = layout.starts
        self.arrived[b] = False
        self.steps[b] = 0
        self.path_length[b] = 0
        shortest = layout.shortest_paths()
        self.shortest[b] = shortest
        self.horizon[b] = cfg.horizon(shortest)
        self.received[b] = 0

    def step(self, moves: np.ndarray, messages: np.ndarray | None = None) -> BatchStep:
        if not self._started:
            raise ValueError("step() called before reset()")
        moves, messages = self._check_actions(moves, messages)
        cfg = self.config
        was_arrived = self.arrived.copy()
        new_pos, collisions = resolve_moves_batch(
            self.positions, moves, self.arrived, self.walls, self.goals
        )
        self.path_length += np.any(new_pos != self.positions, axis=-1)
        self.positions = new_pos
        self.arrived |= np.all(new_pos == self.goals[:, None, :], axis=-1)
        self.steps += 1
        if messages is not None:
            self._deliver(messages)
        all_arrived = self.arrived.all(axis=1)
        rewards = cfg.reward_collision * collisions.astype(np.float32)
        on_way = ~was_arrived
        rewards += on_way * (cfg.reward_step + cfg.reward_goal * self.arrived)
        rewards += all_arrived[:, None] * np.float32(cfg.reward_team)
        truncated = ~all_arrived & (self.steps >= self.horizon)
        finished = np.flatnonzero(all_arrived | truncated)
        result = BatchStep(
            obs=self._observe(),
            rewards=rewards.astype(np.float32),
            terminated=all_arrived,
            truncated=truncated,
            cells=new_pos.copy(),
            collisions=collisions,
            reached_goal=self.arrived.copy(),
            path_length=self.path_length.copy(),
            shortest_path=self.shortest.copy(),
            episode_steps=self.steps.copy(),
            final_obs=None,
            done=finished,
        )
        if finished.size:
            result.final_obs = result.obs.take(finished)
            for b in finished:
                self._reset_copy(int(b))
            result.obs.put(finished, self._observe(finished))
        return result

    def _check_actions(
        self, moves: np.ndarray, messages: np.ndarray | None
    ) -> tuple[np.ndarray, np.ndarray | None]:
        cfg = self.config
        moves = np.asarray(moves)
        shape = (self.num_envs, cfg.n_agents)
        if moves.shape != shape or moves.dtype.kind not in "iu":
            raise ValueError(
                f"moves must be integers of shape {shape}, got {moves.dtype} {moves.shape}"
            )
        if moves.min() < 0 or moves.max() >= N_MOVES:
            raise ValueError(
                f"moves must lie in 0..{N_MOVES - 1}, got values {np.unique(moves).tolist()}"
            )
        if cfg.comm_bits == 0:
            if messages is not None and np.size(messages):
                raise ValueError("messages given but comm_bits is 0")
            return moves.astype(np.int64), None
        expected = (*shape, cfg.comm_bits)
        if messages is None:
            raise ValueError(
                f"messages of shape {expected} are required (comm_bits={cfg.comm_bits})"
            )
        messages = np.asarray(messages)
        if messages.shape != expected:
            raise ValueError(f"messages must have shape {expected}, got {messages.shape}")
        if not np.all((messages == 0) | (messages == 1)):
            raise ValueError("messages must hold only 0 and 1")
        return moves.astype(np.int64), messages.astype(np.uint8)

    def _deliver(self, sent: np.ndarray) -> None:
        cfg = self.config
        received = sent[:, self._others]
        if cfg.bit_flip_prob > 0.0 or cfg.drop_prob > 0.0:
            for b in range(self.num_envs):
                received[b] = channel.corrupt(
                    received[b], cfg.bit_flip_prob, cfg.drop_prob, self._channel_rngs[b]
                )
        self.received = received

    def _observe(self, index: np.ndarray | None = None) -> BatchObs:
        cfg = self.config
        sel = slice(None) if index is None else index
        positions = self.positions[sel]
        tiles = observe_tiles_batch(self.padded[sel], positions, cfg.view)
        if self._padded_blind is not None:
            blind = observe_tiles_batch(self._padded_blind[sel], positions, cfg.view)
            tiles[:, self._blind] = blind[:, self._blind]
        messages = self.received[sel].copy() if cfg.has_channel else None
        position = positions.astype(np.int16) if cfg.observe_position else None
        goal = goal_observations(cfg, self.goals[sel]) if cfg.observes_goal else None
        return BatchObs(tiles, messages, position, goal)


def _generators(seed: int | None) -> tuple[np.random.Generator, np.random.Generator]:
    """A copy's layout and channel generators for ``seed`` (None: fresh entropy)."""
    layout_seq, channel_seq = np.random.SeedSequence(seed).spawn(2)
    return np.random.default_rng(layout_seq), np.random.default_rng(channel_seq)
