"""Straight-through Gumbel-softmax and the symbol ↔ bit-vector code of messages.

A hard straight-through sample is one-hot in the forward pass and has the gradient of
the relaxed softmax in the backward pass (Jang et al. 2017), which is what lets the
discrete messages and the discrete keep/drop edge decisions be trained end to end.

Randomness: every sampler takes an optional ``torch.Generator``; with None it draws from
torch's global RNG, which the training loop seeds in its one seeding block. Unlike
``torch.nn.functional.gumbel_softmax`` this makes a sample reproducible in isolation.
A ``learners.networks.noise.RowNoise`` in its place draws each row from its own stream
(the batched evaluation's one stream per episode).
"""

from __future__ import annotations

import torch
from torch import Tensor

from learners.networks.noise import Noise, uniform, uniform_like

_TINY = 1e-10  # keeps log(u) and log(-log(u)) finite for u at the edges of [0, 1)
_LOGIT_EPS = 1e-7  # the logistic noise is clamped to ±16 (u = 0 has probability 2^-24)


def gumbel_noise(shape: torch.Size | tuple[int, ...], like: Tensor, generator: Noise) -> Tensor:
    """Standard Gumbel samples ``-log(-log(u))``, u ~ U[0, 1), dtype and device of ``like``."""
    u = uniform(shape, generator, like.dtype, like.device)
    return -torch.log(-torch.log(u + _TINY) + _TINY)


def straight_through(soft: Tensor) -> Tensor:
    """One-hot of ``soft``'s argmax over the last axis, with ``soft``'s gradient."""
    index = soft.argmax(dim=-1, keepdim=True)
    hard = torch.zeros_like(soft).scatter_(-1, index, 1.0)
    return hard - soft.detach() + soft


def gumbel_softmax_st(logits: Tensor, tau: float = 1.0, generator: Noise = None) -> Tensor:
    """Hard straight-through Gumbel-softmax sample over the last axis of ``logits``.

    Forward: one-hot of argmax(logits + g), g ~ Gumbel, i.e. an exact sample of
    Categorical(softmax(logits)). Backward: the gradient of softmax((logits + g) / tau).
    """
    if not tau > 0:
        raise ValueError(f"tau={tau!r} is invalid: expected a positive temperature")
    noisy = logits + gumbel_noise(logits.shape, logits, generator)
    return straight_through(torch.softmax(noisy / tau, dim=-1))


def logistic_relaxation(scores: Tensor, tau: float = 1.0, generator: Noise = None) -> Tensor:
    """``sigmoid((scores + ℓ) / tau)``, ℓ ~ Logistic(0, 1): the relaxed keep-vs-drop sample.

    The difference of two Gumbels is Logistic(0, 1), so this is the Gumbel-softmax of
    the logits (score, 0) without the pair axis; it exceeds 0.5 with probability
    sigmoid(score).
    """
    if not tau > 0:
        raise ValueError(f"tau={tau!r} is invalid: expected a positive temperature")
    # Drawn in the memory order of ``scores`` (an edge-major view stays edge-major, so
    # what follows needs no copy); for a contiguous tensor this is torch.rand's draw.
    u = uniform_like(scores, generator)
    logistic = torch.logit(u, _LOGIT_EPS)  # log(u / (1 - u)), u clamped off 0 and 1
    noisy = scores + logistic
    return torch.sigmoid(noisy if tau == 1.0 else noisy / tau)


def binary_gumbel_st(scores: Tensor, tau: float = 1.0, generator: Noise = None) -> Tensor:
    """Hard straight-through keep (1) / drop (0) decisions from keep-vs-drop scores.

    The same estimator as ``gumbel_softmax_st`` on the logits (score, 0): forward 1
    where ``logistic_relaxation`` exceeds 0.5, backward its gradient.
    """
    soft = logistic_relaxation(scores, tau, generator)
    hard = (soft > 0.5).to(soft.dtype)
    return hard - soft.detach() + soft


def bit_table(bits: int, like: Tensor | None = None) -> Tensor:
    """float (2^bits, bits): row s is the binary code of symbol s, most significant bit first."""
    if isinstance(bits, bool) or not isinstance(bits, int) or not 1 <= bits <= 16:
        raise ValueError(f"bits={bits!r} is invalid: expected an integer in 1..16")
    symbols = torch.arange(2**bits)
    shifts = torch.arange(bits - 1, -1, -1)
    table = ((symbols[:, None] >> shifts) & 1).float()
    return table if like is None else table.to(like)


def symbols_to_bits(one_hot: Tensor, table: Tensor) -> Tensor:
    """(..., 2^bits) one-hot symbols → (..., bits) bit vectors; differentiable when one-hot is ST."""
    return one_hot @ table


def bits_to_symbols(bits: Tensor) -> Tensor:
    """(..., bits) 0/1 → int64 (...,) symbol indices (the inverse of ``bit_table``)."""
    weights = 2 ** torch.arange(bits.shape[-1] - 1, -1, -1, device=bits.device)
    return (bits.long() * weights).sum(-1)
