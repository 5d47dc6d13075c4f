"""Observation and action spaces of one agent, and the checks on incoming actions.

Action: ``Dict({"move": Discrete(4), "message": MultiBinary(comm_bits)})``, without
``message`` when ``comm_bits`` is 0. Observation: ``tiles`` int8 (view, view) in the
classes of ``mjnav.world.tiles.Tile``; ``messages`` uint8 (N-1, comm_bits), what each other
agent sent on the previous step (only when there is a channel); ``position`` int16
(row, col) when ``observe_position`` is set; ``goal`` int16 (row, col) when
``goal_known_by`` names some robot: the goal's cell for those robots, ``NO_GOAL`` (-1, -1)
for the others, so every agent has one observation space.

The goal's cell is absolute (the frame of ``position``), not an offset from the robot:
a robot that knows it can name it to a partner in a frame they share, and it stays fixed
while the robot moves (with ``observe_position`` the policy can form the offset itself).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from gymnasium import spaces

from mjnav.world.config import NavConfig
from mjnav.world.maze import N_MOVES
from mjnav.world.tiles import N_TILE_CLASSES

#: The ``goal`` entry of a robot that is not told the goal's cell (no cell is -1).
NO_GOAL = -1


def action_space(config: NavConfig) -> spaces.Dict:
    parts: dict[str, spaces.Space[Any]] = {"move": spaces.Discrete(N_MOVES)}
    if config.comm_bits > 0:
        parts["message"] = spaces.MultiBinary(config.comm_bits)
    return spaces.Dict(parts)


def observation_space(
    config: NavConfig, extras: dict[str, spaces.Space[Any]] | None = None
) -> spaces.Dict:
    """The observation space; ``extras`` are a backend's own entries (e.g. camera images)."""
    v = config.view
    parts: dict[str, spaces.Space[Any]] = {
        "tiles": spaces.Box(0, N_TILE_CLASSES - 1, shape=(v, v), dtype=np.int8)
    }
    if config.has_channel:
        parts["messages"] = spaces.Box(
            0, 1, shape=(config.n_agents - 1, config.comm_bits), dtype=np.uint8
        )
    if config.observe_position:
        parts["position"] = spaces.Box(0, max(config.size) - 1, shape=(2,), dtype=np.int16)
    if config.observes_goal:
        parts["goal"] = spaces.Box(NO_GOAL, max(config.size) - 1, shape=(2,), dtype=np.int16)
    parts.update(extras or {})
    return spaces.Dict(parts)


_INTEGER_TYPES = (int, np.integer)


def goal_observations(config: NavConfig, goal: tuple[int, int] | np.ndarray) -> np.ndarray:
    """int16 (..., N, 2): each robot's ``goal`` entry (the cell, or ``NO_GOAL`` if not
    told) for goal cells (..., 2), e.g. one episode's (2,) or a batch's (B, 2)."""
    cells = np.asarray(goal)
    out = np.full((*cells.shape[:-1], config.n_agents, 2), NO_GOAL, dtype=np.int16)
    out[..., list(config.goal_known_by), :] = cells[..., None, :]
    return out


def parse_action(agent: str, action: Any, comm_bits: int) -> tuple[int, np.ndarray | None]:
    """Check one agent's action and return (move, message bits or None).

    Accepts ``{"move": m, "message": bits}``; when ``comm_bits`` is 0 a bare move
    integer is accepted as well. Raises ``ValueError`` naming the agent and the value.
    """
    if isinstance(action, Mapping):
        extra = set(action) - {"move", "message"}
        if extra:
            raise ValueError(f"action of {agent} has unknown keys {sorted(extra)}")
        if "move" not in action:
            raise ValueError(f"action of {agent} has no 'move': {action!r}")
        move = _parse_move(agent, action["move"])
        if comm_bits == 0:
            if "message" in action and np.size(action["message"]) != 0:
                raise ValueError(
                    f"action of {agent} has a message {action['message']!r} but comm_bits is 0"
                )
            return move, None
        if "message" not in action:
            raise ValueError(f"action of {agent} has no 'message' ({comm_bits} bits expected)")
        return move, _parse_message(agent, action["message"], comm_bits)
    if comm_bits == 0:
        return _parse_move(agent, action), None
    raise ValueError(f"action of {agent} must be a dict with 'move' and 'message', got {action!r}")


def _parse_move(agent: str, move: Any) -> int:
    if isinstance(move, np.ndarray) and move.shape == ():
        move = move.item()
    if isinstance(move, bool) or not isinstance(move, _INTEGER_TYPES) or not 0 <= move < N_MOVES:
        raise ValueError(f"move of {agent} must be an integer in 0..{N_MOVES - 1}, got {move!r}")
    return int(move)


def _parse_message(agent: str, message: Any, comm_bits: int) -> np.ndarray:
    try:
        bits = np.asarray(message)
    except (TypeError, ValueError):
        raise ValueError(f"message of {agent} is not an array: {message!r}") from None
    if bits.shape != (comm_bits,):
        raise ValueError(
            f"message of {agent} must have shape ({comm_bits},), got shape {bits.shape}: {message!r}"
        )
    if bits.dtype.kind not in "biuf" or not np.all((bits == 0) | (bits == 1)):
        raise ValueError(f"message of {agent} must hold only 0 and 1, got {message!r}")
    return bits.astype(np.uint8)
