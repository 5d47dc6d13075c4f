"""Random draws per batch row: one stream for each row's episode.

A batched evaluation plays many episodes at once; for its results not to depend on
which episodes share a forward pass, nor on how many, each episode draws from a
stream of its own. ``RowNoise`` holds one ``numpy.random.Generator`` per row and
stands in for a ``torch.Generator`` wherever the policy samples: the move
(``learners.networks.policy.sample_moves``), the message symbol and the MLP abstractor's
keep decisions (``learners.networks.gumbel``), the random masks
(``learners.networks.random_masks``). Each site draws through ``uniform``,
``uniform_like`` or ``categorical``: with a ``torch.Generator`` or None (torch's global
generator) they make the very torch call the site made before, so training draws what
it drew; with a ``RowNoise`` row r's values are the next ones of row r's stream, drawn
in the row's own order, whatever the other rows.

A batch of k·B rows for a ``RowNoise`` of B streams is read as k blocks of the same B
rows (a shared policy runs the whole team as one agent-major batch,
``learners.networks.team.team_step``): row j draws from stream j mod B, the blocks in
order, so an episode draws its agents' values one after the other.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import torch
from torch import Tensor


class RowNoise:
    """One ``numpy.random.Generator`` per batch row (module docstring)."""

    def __init__(self, generators: Sequence[np.random.Generator]) -> None:
        if not generators:
            raise ValueError("RowNoise needs at least one generator (one per batch row)")
        self.generators = list(generators)

    def __len__(self) -> int:
        return len(self.generators)

    def draw(self, shape: torch.Size | tuple[int, ...]) -> np.ndarray:
        """float32 (shape) uniform on [0, 1): row j's values from stream j mod B."""
        streams = len(self.generators)
        rows = shape[0] if len(shape) else 0
        if rows % streams or rows == 0:
            raise ValueError(
                f"a batch of shape {tuple(shape)} does not match RowNoise's {streams} rows: "
                f"expected a positive multiple of {streams} rows"
            )
        out = np.empty((rows, math.prod(shape[1:])), np.float32)
        for start in range(0, rows, streams):
            for generator, row in zip(self.generators, out[start : start + streams], strict=True):
                generator.random(dtype=np.float32, out=row)
        return out.reshape(shape)


Noise = torch.Generator | RowNoise | None
"""What a sampling site takes: a torch generator, torch's global one (None), or rows'."""


def uniform(
    shape: torch.Size | tuple[int, ...],
    generator: Noise,
    dtype: torch.dtype = torch.float32,
    device: torch.device | str | None = None,
) -> Tensor:
    """Uniform samples on [0, 1): ``torch.rand`` with a torch generator or None."""
    if isinstance(generator, RowNoise):
        return torch.from_numpy(generator.draw(shape)).to(dtype=dtype, device=device)
    return torch.rand(shape, generator=generator, dtype=dtype, device=device)


def uniform_like(like: Tensor, generator: Noise) -> Tensor:
    """Uniform samples on [0, 1) with the shape, dtype, device and memory layout of
    ``like``: torch draws them in memory order (``Tensor.uniform_``), a ``RowNoise`` by
    rows."""
    out = torch.empty_like(like)
    if isinstance(generator, RowNoise):
        return out.copy_(torch.from_numpy(generator.draw(like.shape)))
    return out.uniform_(generator=generator)


def categorical(probs: Tensor, generator: Noise) -> Tensor:
    """int64 (B,) one index per row drawn from the probabilities ``probs`` (B, K):
    ``torch.multinomial`` with a torch generator or None; with a ``RowNoise`` the
    inverse of each row's cumulative distribution at one uniform draw of its stream
    (never an index of probability 0)."""
    if not isinstance(generator, RowNoise):
        return torch.multinomial(probs, 1, generator=generator).squeeze(-1)
    cdf = probs.double().cumsum(-1)  # in double, u·total stays below the total
    u = torch.from_numpy(generator.draw((probs.shape[0], 1))).double()
    index = torch.searchsorted(cdf, u * cdf[:, -1:], right=True).squeeze(-1)
    return index.clamp_max(probs.shape[-1] - 1)
