"""The env with a flat ``Box`` observation and a flat action, for single-policy trainers.

Vectorising bridges and single-agent libraries (SuperSuit's
``pettingzoo_env_to_vec_env_v1``, Stable-Baselines3, CleanRL's PettingZoo scripts)
take a ``Box`` observation and a ``Discrete`` or ``MultiDiscrete`` action, not the
``Dict`` spaces of ``mjnav.envs.env.CoopNavEnv``. ``FlatNavEnv`` wraps the env and
translates both ways; the world, the rewards and the episode rules are the env's.

Observation: one float32 vector, the concatenation, in this order, of
- ``tiles``: the view × view tile classes row by row, one-hot (``tiles="onehot"``,
  view² × 5 entries in {0, 1}) or as the class integers (``tiles="int"``, view²
  entries in 0..4, ``mjnav.world.tiles.Tile``);
- ``messages``: the bits received from each other agent, (N-1) × comm_bits entries
  (only when the env has a channel);
- ``position``: the agent's own (row, col) in cells (only with ``observe_position``);
- ``goal``: the goal's (row, col), or (-1, -1) for a robot not told it (only when
  ``goal_known_by`` names some robot, ``mjnav.envs.spaces``).

``FlatNavEnv.segments`` gives each part's slice of the vector. A backend's extra
entries (the MuJoCo camera images of ``return_image``) are left out.

Action: ``Discrete(4)`` (the move) without a channel; with one,
``MultiDiscrete([4, 2, ..., 2])``: the move, then one entry per message bit.
"""

from __future__ import annotations

from typing import Any

import numpy as np
from gymnasium import spaces
from pettingzoo import ParallelEnv

from mjnav.envs.env import CoopNavEnv
from mjnav.envs.spaces import NO_GOAL
from mjnav.world.maze import N_MOVES
from mjnav.world.tiles import N_TILE_CLASSES

#: Tile encodings of the flat observation (``tiles=``).
FLAT_ENCODINGS = ("onehot", "int")


class FlatNavEnv(ParallelEnv):
    """``CoopNavEnv`` with a flat float32 ``Box`` observation and a flat action."""

    def __init__(self, env: CoopNavEnv, tiles: str = "onehot"):
        if tiles not in FLAT_ENCODINGS:
            raise ValueError(
                f"tiles={tiles!r} is not an encoding: expected one of {FLAT_ENCODINGS}"
            )
        self.env = env
        self.tiles = tiles
        cfg = env.config
        self.config = cfg
        self.metadata = {**env.metadata, "name": f"{env.metadata['name']}_flat_{tiles}"}
        self.possible_agents = list(env.possible_agents)
        n_view = cfg.view * cfg.view
        lows: list[np.ndarray] = []
        highs: list[np.ndarray] = []
        segments: dict[str, slice] = {}

        def add(name: str, size: int, high: float, low: float = 0.0) -> None:
            start = sum(len(x) for x in lows)
            segments[name] = slice(start, start + size)
            lows.append(np.full(size, low, np.float32))
            highs.append(np.full(size, high, np.float32))

        if tiles == "onehot":
            add("tiles", n_view * N_TILE_CLASSES, 1.0)
        else:
            add("tiles", n_view, N_TILE_CLASSES - 1)
        if cfg.has_channel:
            add("messages", (cfg.n_agents - 1) * cfg.comm_bits, 1.0)
        if cfg.observe_position:
            add("position", 2, max(cfg.size) - 1)
        if cfg.observes_goal:
            add("goal", 2, max(cfg.size) - 1, NO_GOAL)
        self.segments = segments
        self._observation_space = spaces.Box(np.concatenate(lows), np.concatenate(highs))
        self._action_space: spaces.Space[Any] = (
            spaces.MultiDiscrete([N_MOVES] + [2] * cfg.comm_bits)
            if cfg.comm_bits
            else spaces.Discrete(N_MOVES)
        )

    # -- the PettingZoo API ---------------------------------------------------
    @property
    def agents(self) -> list[str]:  # type: ignore[override]
        return self.env.agents

    @property
    def render_mode(self) -> str | None:  # type: ignore[override]
        return self.env.render_mode

    @property
    def unwrapped(self) -> CoopNavEnv:  # type: ignore[override]
        return self.env

    def observation_space(self, agent: str) -> spaces.Box:
        self.env.observation_space(agent)  # checks the name
        return self._observation_space

    def action_space(self, agent: str) -> spaces.Space[Any]:
        self.env.action_space(agent)
        return self._action_space

    def reset(
        self, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, np.ndarray], dict[str, dict[str, Any]]]:
        obs, infos = self.env.reset(seed=seed, options=options)
        return self._flatten_all(obs), infos

    def step(self, actions: dict[str, Any]):  # type: ignore[override]
        if not isinstance(actions, dict):
            raise ValueError(
                f"actions must be a dict keyed by agent name, got {type(actions).__name__}"
            )
        nested = {agent: self.unflatten_action(agent, a) for agent, a in actions.items()}
        obs, rewards, terminations, truncations, infos = self.env.step(nested)
        return self._flatten_all(obs), rewards, terminations, truncations, infos

    def render(self) -> np.ndarray | None:
        return self.env.render()

    def close(self) -> None:
        self.env.close()

    # -- translation ----------------------------------------------------------
    def flatten_observation(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """One agent's ``Dict`` observation as the flat vector (order in ``segments``)."""
        out = np.empty(self._observation_space.shape, np.float32)
        tiles = obs["tiles"].reshape(-1)
        seg = self.segments["tiles"]
        if self.tiles == "onehot":
            block = out[seg].reshape(-1, N_TILE_CLASSES)
            block[:] = 0.0
            block[np.arange(len(tiles)), tiles] = 1.0
        else:
            out[seg] = tiles
        if "messages" in self.segments:
            out[self.segments["messages"]] = obs["messages"].reshape(-1)
        if "position" in self.segments:
            out[self.segments["position"]] = obs["position"]
        if "goal" in self.segments:
            out[self.segments["goal"]] = obs["goal"]
        return out

    def unflatten_action(self, agent: str, action: Any) -> dict[str, Any]:
        """A flat action as the env's ``{"move": m, "message": bits}``.

        Raises ``ValueError`` naming the agent and the value when it is not in the
        flat action space.
        """
        bits = self.config.comm_bits
        a = np.asarray(action)
        if bits == 0:
            if a.shape not in ((), (1,)) or a.dtype.kind not in "iu":
                raise ValueError(
                    f"action of {agent} must be an integer move in 0..{N_MOVES - 1}, got {action!r}"
                )
            return {"move": int(a.reshape(()))}
        if a.shape != (bits + 1,) or a.dtype.kind not in "iu":
            raise ValueError(
                f"action of {agent} must be {bits + 1} integers (move in 0..{N_MOVES - 1}, then {bits} bits), "
                f"got {action!r}"
            )
        return {"move": int(a[0]), "message": a[1:]}

    def _flatten_all(self, obs: dict[str, dict[str, np.ndarray]]) -> dict[str, np.ndarray]:
        return {agent: self.flatten_observation(o) for agent, o in obs.items()}
