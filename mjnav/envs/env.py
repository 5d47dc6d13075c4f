"""The PettingZoo ``ParallelEnv`` of cooperative navigation, for every backend.

``CoopNavEnv`` owns what all backends share: seeding, layouts, action checks,
rewards, the message channel, termination and the observation dicts. A backend
(``mjnav.envs.grid.GridBackend``, the MuJoCo backend) only executes the moves and
produces each agent's tiles, so a policy trained on one runs unchanged on another.

Episode rules: an agent that reaches the goal gets ``reward_goal`` once and stays
there; it remains in ``agents``, its moves are ignored and it keeps sending and
receiving messages. When every agent has arrived each gets ``reward_team`` and the
episode terminates for all; at its horizon (``max_steps``, or with ``max_steps_factor``
a multiple of the farthest robot's shortest path: ``NavConfig.horizon``) it truncates
for all.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from mjnav.envs.spaces import action_space, goal_observations, observation_space, parse_action
from mjnav.world import channel
from mjnav.world.config import NavConfig
from mjnav.world.maze import Cell, Layout, generate_layout

ENV_NAME = "coop_nav_v0"


class Backend(Protocol):
    """What a backend does; ``CoopNavEnv`` does everything else."""

    def reset(self, layout: Layout, rng: np.random.Generator) -> list[dict[str, Any]]:
        """Start an episode on ``layout``; the extra info entries of each agent at reset
        (the same keys ``execute`` reports, so an agent's info keys never change).
        ``rng`` draws the backend's own randomness (e.g. camera noise), seeded by the env."""
        ...

    def execute(
        self, positions: list[Cell], moves: list[int], arrived: list[bool]
    ) -> tuple[list[Cell], list[int], list[dict[str, Any]]]:
        """Carry out one decision step: new cells, collisions and extra info per agent."""
        ...

    def observe(self, positions: list[Cell]) -> tuple[list[np.ndarray], list[dict[str, Any]]]:
        """Tiles of each agent (int8 view × view), plus extra observation entries per agent."""
        ...

    def render(self, positions: list[Cell]) -> np.ndarray: ...

    def close(self) -> None: ...

    @property
    def observation_extras(self) -> dict[str, spaces.Space]:
        """Spaces of the extra entries ``observe`` adds (empty for the grid backend)."""
        ...


class CoopNavEnv(ParallelEnv):
    """Cooperative navigation of ``n_agents`` robots to one goal (PettingZoo parallel API)."""

    metadata = {"name": ENV_NAME, "render_modes": ["rgb_array"], "is_parallelizable": True}

    def __init__(self, config: NavConfig, backend: Backend, render_mode: str | None = None):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(
                f"render_mode={render_mode!r} is not supported: expected None or 'rgb_array'"
            )
        self.config = config
        self.backend = backend
        self.render_mode = render_mode
        self.possible_agents = list(config.agent_names)
        self.agents: list[str] = []
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        self._action_space = action_space(config)
        self._observation_space = observation_space(config, backend.observation_extras)
        self._pinned = config.pinned_layout
        self._layout_rng: np.random.Generator | None = None
        self._channel_rng: np.random.Generator | None = None
        self._backend_rng: np.random.Generator | None = None
        self.layout: Layout | None = None
        self._horizon = config.max_steps
        self._goal_obs: np.ndarray | None = None
        self._started = False

    # -- spaces ---------------------------------------------------------------
    def observation_space(self, agent: str) -> spaces.Dict:
        self._check_name(agent)
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Dict:
        self._check_name(agent)
        return self._action_space

    def _check_name(self, agent: str) -> None:
        if agent not in self._index:
            raise ValueError(f"unknown agent {agent!r}; agents are {self.possible_agents}")

    # -- episode --------------------------------------------------------------
    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, dict[str, np.ndarray]], dict[str, dict[str, Any]]]:
        if seed is not None or self._layout_rng is None:
            # Children 0 and 1 are the layout and channel streams the batch backend draws
            # too (mjnav.envs.batch); child 2 is the backend's own (camera noise).
            layout_seq, channel_seq, backend_seq = np.random.SeedSequence(seed).spawn(3)
            self._layout_rng = np.random.default_rng(layout_seq)
            self._channel_rng = np.random.default_rng(channel_seq)
            self._backend_rng = np.random.default_rng(backend_seq)
        # Other option keys are ignored, as PettingZoo's API test expects.
        self.layout = self._draw_layout((options or {}).get("layout"))
        cfg = self.config
        self.agents = list(self.possible_agents)
        self._positions: list[Cell] = list(self.layout.starts)
        self._arrived = [False] * cfg.n_agents
        self._path_length = [0] * cfg.n_agents
        self._shortest = self.layout.shortest_paths()
        self._horizon = cfg.horizon(self._shortest)
        self._goal_obs = goal_observations(cfg, self.layout.goal) if cfg.observes_goal else None
        self._steps = 0
        self._received = np.zeros((cfg.n_agents, max(cfg.n_agents - 1, 0), cfg.comm_bits), np.uint8)
        extra = self.backend.reset(self.layout, self._backend_rng)
        self._started = True
        return self._observations(), self._infos([0] * cfg.n_agents, extra)

    def _draw_layout(self, layout: Layout | None) -> Layout:
        cfg = self.config
        layout = layout if layout is not None else self._pinned
        if layout is None:
            assert self._layout_rng is not None
            return generate_layout(
                cfg.size,
                cfg.density,
                cfg.n_agents,
                self._layout_rng,
                cfg.max_layout_tries,
                cfg.goal_cells,
            )
        if not isinstance(layout, Layout):
            raise ValueError(f"options['layout'] must be a mjnav.world.maze.Layout, got {layout!r}")
        if layout.n_agents != cfg.n_agents:
            raise ValueError(
                f"layout has {layout.n_agents} starts but the env has n_agents={cfg.n_agents}"
            )
        if max(layout.shape) > max(cfg.size) and (cfg.observe_position or cfg.observes_goal):
            raise ValueError(
                f"layout shape {layout.shape} exceeds size {cfg.size} of the position space"
            )
        return layout

    def step(self, actions: dict[str, Any]):  # type: ignore[override]
        if not self._started:
            raise ValueError("step() called before reset()")
        if not self.agents:
            raise ValueError("step() called after the episode ended; call reset()")
        moves, sent = self._parse_actions(actions)
        cfg = self.config
        was_arrived = list(self._arrived)
        new_positions, collisions, extra = self.backend.execute(self._positions, moves, was_arrived)
        goal = self.layout.goal  # type: ignore[union-attr]
        for i, (old, new) in enumerate(zip(self._positions, new_positions, strict=True)):
            if old != new:
                self._path_length[i] += 1
            if new == goal:
                self._arrived[i] = True
        self._positions = list(new_positions)
        self._steps += 1
        if sent is not None:
            self._received = channel.deliver(
                sent, cfg.bit_flip_prob, cfg.drop_prob, self._channel_rng
            )
        all_arrived = all(self._arrived)
        rewards = {}
        for i, agent in enumerate(self.possible_agents):
            r = cfg.reward_collision * collisions[i]
            if not was_arrived[i]:
                r += cfg.reward_step
                if self._arrived[i]:
                    r += cfg.reward_goal
            if all_arrived:
                r += cfg.reward_team
            rewards[agent] = float(r)
        # A backend reports a physics fault in its info; the episode cannot go on.
        fault = any(e.get("physics_error") for e in extra)
        truncated = not all_arrived and (fault or self._steps >= self._horizon)
        terminations = dict.fromkeys(self.possible_agents, all_arrived)
        truncations = dict.fromkeys(self.possible_agents, truncated)
        observations = self._observations()
        infos = self._infos(collisions, extra)
        if all_arrived or truncated:
            self.agents = []
        return observations, rewards, terminations, truncations, infos

    def _parse_actions(self, actions: dict[str, Any]) -> tuple[list[int], np.ndarray | None]:
        if not isinstance(actions, dict):
            raise ValueError(
                f"actions must be a dict keyed by agent name, got {type(actions).__name__}"
            )
        extra = [a for a in actions if a not in self._index]
        if extra:
            raise ValueError(
                f"actions for unknown agents {extra}; agents are {self.possible_agents}"
            )
        missing = [a for a in self.agents if a not in actions]
        if missing:
            raise ValueError(f"no action for agents {missing}")
        bits = self.config.comm_bits
        moves = [0] * self.config.n_agents
        sent = np.zeros((self.config.n_agents, bits), np.uint8) if bits else None
        for agent, action in actions.items():
            i = self._index[agent]
            moves[i], message = parse_action(agent, action, bits)
            if sent is not None:
                sent[i] = message
        return moves, sent

    def _observations(self) -> dict[str, dict[str, np.ndarray]]:
        tiles, extra = self.backend.observe(self._positions)
        cfg = self.config
        obs = {}
        for i, agent in enumerate(self.possible_agents):
            o = {"tiles": tiles[i], **extra[i]}
            if cfg.has_channel:
                o["messages"] = self._received[i].copy()
            if cfg.observe_position:
                o["position"] = np.array(self._positions[i], dtype=np.int16)
            if self._goal_obs is not None:
                o["goal"] = self._goal_obs[i].copy()
            obs[agent] = o
        return obs

    def _infos(
        self, collisions: list[int], extra: list[dict[str, Any]]
    ) -> dict[str, dict[str, Any]]:
        return {
            agent: {
                "cell": self._positions[i],
                "reached_goal": self._arrived[i],
                "collisions": collisions[i],
                "shortest_path": self._shortest[i],
                "path_length": self._path_length[i],
                "step": self._steps,
                **extra[i],
            }
            for i, agent in enumerate(self.possible_agents)
        }

    # -- rendering ------------------------------------------------------------
    def render(self) -> np.ndarray | None:
        if self.render_mode is None:
            return None
        if self.layout is None:
            raise ValueError("render() called before reset()")
        return self.backend.render(self._positions)

    def close(self) -> None:
        self.backend.close()

    @property
    def positions(self) -> list[Cell]:
        """Every agent's current cell, agent order."""
        return list(self._positions)

    @property
    def arrived(self) -> list[bool]:
        return list(self._arrived)

    @property
    def steps(self) -> int:
        return self._steps

    @property
    def horizon(self) -> int:
        """Steps after which this episode truncates (``NavConfig.horizon``)."""
        return self._horizon
