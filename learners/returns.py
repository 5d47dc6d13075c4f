"""Small algorithm kernels of A3C: n-step returns, advantages and the actor-critic loss.

Time-major tensors: (T, B) for a rollout of T steps over B env copies.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
from torch import Tensor


def n_step_returns(rewards: Tensor, dones: Tensor, bootstrap: Tensor, gamma: float) -> Tensor:
    """R_t = r_t + γ (1 - done_t) R_{t+1}, with R_T = V(s_T) (``bootstrap``).

    Args:
        rewards: (T, B) reward of each step.
        dones: (T, B) 1 where the episode ended at step t (no bootstrap across it).
        bootstrap: (B,) value of the state after the last step.
        gamma: discount in [0, 1].
    """
    if not 0.0 <= gamma <= 1.0:
        raise ValueError(f"gamma={gamma!r} is invalid: expected a discount in [0, 1]")
    if rewards.shape != dones.shape or rewards.shape[1:] != bootstrap.shape:
        raise ValueError(
            f"expected rewards and dones (T, B) and bootstrap (B,); got {tuple(rewards.shape)}, "
            f"{tuple(dones.shape)}, {tuple(bootstrap.shape)}"
        )
    running = bootstrap
    out = torch.empty_like(rewards)
    keep = 1.0 - dones.to(rewards.dtype)
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = rewards[t] + gamma * keep[t] * running
        out[t] = running
    return out


def advantages(returns: Tensor, values: Tensor) -> Tensor:
    """A_t = R_t - V(s_t), detached: the actor's weight, not a path into the critic."""
    return (returns - values).detach()


@dataclass(frozen=True)
class ActorCriticLoss:
    """The three terms of one actor-critic's loss (means over T·B)."""

    policy: Tensor
    """-E[log π(a_t|s_t) A_t]."""
    value: Tensor
    """E[(R_t - V(s_t))²] / 2."""
    entropy: Tensor
    """E[H(π(·|s_t))]."""

    def total(self, value_coef: float, entropy_coef: float) -> Tensor:
        return self.policy + value_coef * self.value - entropy_coef * self.entropy


def actor_critic_loss(
    logits: Tensor, actions: Tensor, values: Tensor, returns: Tensor
) -> ActorCriticLoss:
    """Loss terms from logits (T, B, A), taken actions (T, B), values and returns (T, B)."""
    log_probs = torch.log_softmax(logits, dim=-1)
    taken = log_probs.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    entropy = -(log_probs.exp() * log_probs).sum(-1)
    return ActorCriticLoss(
        policy=-(taken * advantages(returns, values)).mean(),
        value=0.5 * (returns - values).square().mean(),
        entropy=entropy.mean(),
    )
