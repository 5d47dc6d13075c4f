"""From the env's observation dicts (numpy) to the tensors the policy reads.

One agent's observation is ``{"tiles": int8 (view, view), "messages": uint8 (N-1, bits),
"position": int16 (2,), "goal": int16 (2,)}`` (the last three only when the env has
them, see ``mjnav.envs.spaces``), plus an optional ``"arrived"`` bool the acting code adds from the
env's ``reached_goal`` (an agent knows it was paid for arriving) and an optional
``"last_move"`` int (the agent's previous move, -1 at the start of an episode), which
the acting code keeps for policies with ``observe_last_move``. ``observation_tensors`` accepts one such dict, a dict of the same
arrays with a leading batch axis, or a list of single dicts, and always returns a batch.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor

from mjnav.world.graph import node_features
from mjnav.world.maze import N_MOVES

#: Width of ``ObservationBatch.goal``: the told flag and the scaled (row, col).
GOAL_FEATURES = 3


@dataclass(frozen=True)
class ObservationBatch:
    """A batch of one agent's observations as float32 tensors."""

    features: Tensor
    """(B, view², 7) node features: one-hot tile class and (x, y) in [-1, 1]."""
    messages: Tensor | None
    """(B, (N-1)·bits) received bits as 0.0/1.0, or None without a channel."""
    position: Tensor | None
    """(B, 2) own (row, col) scaled to [-1, 1] by the maze size, or None if not observed."""
    arrived: Tensor | None = None
    """(B, 1) 1.0 where the agent already waits on the goal; None reads as not arrived."""
    agent: Tensor | None = None
    """(B, n_agents) one-hot id of the agent (read by shared-parameter policies)."""
    last_move: Tensor | None = None
    """(B, 4) one-hot previous move (all zeros at the start of an episode), or None."""
    goal: Tensor | None = None
    """(B, 3) whether the agent was told the goal's cell (1.0 or 0.0), then that cell
    scaled as ``position`` (zeros when not told), or None if the env tells no one."""

    def __len__(self) -> int:
        return self.features.shape[0]

    def rows(self, index: slice) -> ObservationBatch:
        """The observations of the rows in ``index`` (views, no copies)."""
        values = (getattr(self, f.name) for f in dataclasses.fields(self))
        return ObservationBatch(*(None if v is None else v[index] for v in values))


def _stack(observations: Sequence[Mapping[str, np.ndarray]]) -> dict[str, np.ndarray]:
    keys = set(observations[0])
    for k, o in enumerate(observations):
        if set(o) != keys:
            raise ValueError(
                f"observation {k} has keys {sorted(o)}, expected those of the first: {sorted(keys)}"
            )
    return {key: np.stack([o[key] for o in observations]) for key in keys}


def observation_tensors(
    observations: Mapping[str, np.ndarray] | Sequence[Mapping[str, np.ndarray]],
    size: tuple[int, int] | None = None,
) -> ObservationBatch:
    """Tensors of one observation, a batched observation dict or a list of observations.

    Args:
        observations: see the module docstring.
        size: the maze (H, W), needed only to scale ``position`` and ``goal``.
    """
    if isinstance(observations, Sequence):
        if not observations:
            raise ValueError("observation_tensors got an empty list of observations")
        observations = _stack(observations)
    if "tiles" not in observations:
        raise ValueError(f"an observation needs 'tiles'; got keys {sorted(observations)}")
    tiles = np.asarray(observations["tiles"])
    single = tiles.ndim == 2
    if tiles.ndim not in (2, 3):
        raise ValueError(f"tiles must be (view, view) or (B, view, view), got {tiles.shape}")

    def batched(key: str) -> np.ndarray | None:
        if key not in observations:
            return None
        value = np.asarray(observations[key])
        return value[None] if single else value

    features = torch.from_numpy(node_features(tiles[None] if single else tiles))
    messages = batched("messages")
    position = batched("position")
    message_tensor = None
    if messages is not None:
        message_tensor = torch.from_numpy(messages.reshape(len(messages), -1).astype(np.float32))
    position_tensor = None
    if position is not None:
        position_tensor = torch.from_numpy(_scaled_cells(position, size, "position"))
    goal = batched("goal")
    goal_tensor = None
    if goal is not None:
        told = np.all(goal >= 0, axis=-1, keepdims=True)
        cells = np.where(told, _scaled_cells(goal, size, "goal"), 0.0)
        goal_tensor = torch.from_numpy(np.concatenate([told, cells], axis=-1).astype(np.float32))
    arrived = batched("arrived")
    arrived_tensor = None
    if arrived is not None:
        arrived_tensor = torch.from_numpy(arrived.reshape(len(arrived), 1).astype(np.float32))
    last = batched("last_move")
    last_tensor = None
    if last is not None:
        last = last.reshape(len(last)).astype(np.int64)
        if ((last < -1) | (last >= N_MOVES)).any():
            raise ValueError(
                f"last_move holds {sorted(set(last.tolist()))}: expected moves 0..{N_MOVES - 1} "
                "or -1 (none yet)"
            )
        eye = np.eye(N_MOVES + 1, N_MOVES, dtype=np.float32)  # row N_MOVES (index -1): zeros
        last_tensor = torch.from_numpy(eye[last])
    return ObservationBatch(
        features,
        message_tensor,
        position_tensor,
        arrived_tensor,
        last_move=last_tensor,
        goal=goal_tensor,
    )


def _scaled_cells(cells: np.ndarray, size: tuple[int, int] | None, key: str) -> np.ndarray:
    """float32 (row, col) cells scaled to [-1, 1] by the maze ``size``."""
    if size is None:
        raise ValueError(f"observations carry {key!r}: pass the maze size to scale it")
    scale = np.maximum(np.asarray(size, dtype=np.float32) - 1.0, 1.0)
    return 2.0 * cells.astype(np.float32) / scale - 1.0
