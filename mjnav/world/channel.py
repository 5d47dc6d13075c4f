"""The message channel: what each agent receives of the bits the others sent.

Messages sent at step t arrive at step t+1. Every directed link (sender → receiver)
is an independent channel: with ``drop_prob`` the whole message is lost and arrives
as zeros; otherwise each bit flips with ``bit_flip_prob``. With both at zero the
channel is perfect and draws nothing from the generator.
"""

from __future__ import annotations

import numpy as np


def others(n_agents: int) -> np.ndarray:
    """int (N, N-1): for each receiver i, the senders j ≠ i in increasing order."""
    return np.array(
        [[j for j in range(n_agents) if j != i] for i in range(n_agents)], dtype=np.int64
    )


def deliver(
    sent: np.ndarray,
    bit_flip_prob: float,
    drop_prob: float,
    rng: np.random.Generator | None,
) -> np.ndarray:
    """Deliver one step of messages in one world.

    Args:
        sent: uint8 (N, bits) the bits each agent sent.
        rng: the channel's generator; only drawn from when the channel is noisy.

    Returns:
        uint8 (N, N-1, bits): row i holds what receiver i got from each other agent.
    """
    n = sent.shape[0]
    received = sent[others(n)]
    if bit_flip_prob > 0.0 or drop_prob > 0.0:
        assert rng is not None, "a noisy channel needs a generator"
        received = corrupt(received, bit_flip_prob, drop_prob, rng)
    return received


def corrupt(
    received: np.ndarray, bit_flip_prob: float, drop_prob: float, rng: np.random.Generator
) -> np.ndarray:
    """Apply flips and drops to (..., bits) messages, each link independently."""
    out = received.copy()
    if bit_flip_prob > 0.0:
        out ^= (rng.random(out.shape) < bit_flip_prob).astype(np.uint8)
    if drop_prob > 0.0:
        out[rng.random(out.shape[:-1]) < drop_prob] = 0
    return out
