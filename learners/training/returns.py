"""Small algorithm kernels of A3C: n-step returns, GAE, advantage scaling, the actor-critic loss,
the signalling and listening bonuses.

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


def gae(
    rewards: Tensor,
    values: Tensor,
    next_values: Tensor,
    terminated: Tensor,
    done: Tensor,
    gamma: float,
    lam: float,
) -> Tensor:
    """Generalised advantage estimates (Schulman et al. 2016), (T, B).

    δ_t = r_t + γ (1 - terminated_t) V'_t - V(s_t), A_t = δ_t + γλ (1 - done_t) A_{t+1}.

    Args:
        rewards: (T, B) reward of each step.
        values: (T, B) V(s_t) (detached by the caller or not; the result is detached).
        next_values: (T, B) V of the state after step t: V(s_{t+1}) inside an episode,
            the value of the final observation where the episode was truncated (time
            limit: the state still had a future), anything where it terminated.
        terminated: (T, B) 1 where the episode ended for good at step t (no bootstrap).
        done: (T, B) 1 where the episode ended at step t either way (the trace stops).
        gamma: discount in [0, 1]; lam: λ in [0, 1] (1 gives n-step returns, 0 TD(0)).
    """
    if not 0.0 <= gamma <= 1.0 or not 0.0 <= lam <= 1.0:
        raise ValueError(f"gamma={gamma!r}, lam={lam!r}: expected both in [0, 1]")
    shapes = {tuple(x.shape) for x in (rewards, values, next_values, terminated, done)}
    if len(shapes) != 1 or rewards.dim() != 2:
        raise ValueError(f"expected five (T, B) tensors of one shape, got shapes {sorted(shapes)}")
    values, next_values = values.detach(), next_values.detach()
    delta = rewards + gamma * (1.0 - terminated.to(rewards.dtype)) * next_values - values
    carry = gamma * lam * (1.0 - done.to(rewards.dtype))
    out = torch.empty_like(rewards)
    running = torch.zeros_like(rewards[0])
    for t in range(rewards.shape[0] - 1, -1, -1):
        running = delta[t] + carry[t] * running
        out[t] = running
    return out


def normalize(x: Tensor, mask: Tensor | None = None, eps: float = 1e-8) -> Tensor:
    """(x - mean) / std over the entries where ``mask`` is 1 (all when None)."""
    if mask is None:
        return (x - x.mean()) / (x.std(unbiased=False) + eps)
    weight = mask.to(x.dtype)
    count = weight.sum().clamp_min(1.0)
    mean = (x * weight).sum() / count
    var = ((x - mean).square() * weight).sum() / count
    return (x - mean) / (var.sqrt() + eps)


class RunningScale:
    """Divides advantages by a running RMS over rollouts (per trailing index).

    Per-rollout normalisation rescales every rollout to unit size, including the many
    rollouts of a long-episode task that hold no reward at all: their advantages are
    the critic's noise, blown up to the size of a real signal. On the paper setting
    (1024-step episodes, ~0.7 episode ends per 512-sample rollout) the move policy's
    entropy did not move in 500k steps that way. A running RMS keeps quiet rollouts
    quiet and still makes the step size independent of the reward scale.

    Args:
        decay: EMA factor of the second moment per rollout (bias-corrected like Adam's).
    """

    def __init__(self, decay: float = 0.99, eps: float = 1e-8):
        if not 0.0 <= decay < 1.0:
            raise ValueError(f"decay={decay!r} is invalid: expected a value in [0, 1)")
        self.decay, self.eps = decay, eps
        self.second_moment: Tensor | None = None
        self.count = 0

    def __call__(self, adv: Tensor) -> Tensor:
        """(T, B, ...) advantages → the same divided by the running RMS of each (...) index."""
        square = adv.detach().square().mean(dim=(0, 1))
        if self.second_moment is None:
            self.second_moment = torch.zeros_like(square)
        self.second_moment = self.decay * self.second_moment + (1 - self.decay) * square
        self.count += 1
        rms = (self.second_moment / (1 - self.decay**self.count)).sqrt()
        return adv / (rms + self.eps)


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


def masked_mean(x: Tensor, mask: Tensor | None) -> Tensor:
    """Mean of ``x`` over the entries where ``mask`` is 1 (all when None)."""
    if mask is None:
        return x.mean()
    weight = mask.to(x.dtype)
    return (x * weight).sum() / weight.sum().clamp_min(1.0)


def actor_critic_loss(
    logits: Tensor,
    actions: Tensor,
    values: Tensor,
    returns: Tensor,
    weights: Tensor | None = None,
    active: Tensor | None = None,
) -> ActorCriticLoss:
    """Loss terms from logits (T, B, A), taken actions (T, B), values and returns (T, B).

    ``weights`` (T, B) are the actor's advantage weights (default ``returns - values``,
    detached), e.g. normalised GAE. ``active`` (T, B) masks the policy and entropy terms:
    0 where the action had no effect (an arrived agent's moves), so it adds no variance.
    The critic learns from every step.
    """
    log_probs = torch.log_softmax(logits, dim=-1)
    taken = log_probs.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    entropy = -(log_probs.exp() * log_probs).sum(-1)
    weights = advantages(returns, values) if weights is None else weights.detach()
    return ActorCriticLoss(
        policy=-masked_mean(taken * weights, active),
        value=0.5 * (returns - values).square().mean(),
        entropy=masked_mean(entropy, active),
    )


def signalling_bonus(logits: Tensor) -> Tensor:
    """H(π̄) − mean H(π) of a batch of message policies, logits (..., S), in nats.

    π̄ is the batch's mean policy: the bonus is the plug-in mutual information between the
    symbol and which of the batch's states sent it, 0 when every state has the same
    policy and log S at most (each state names its own symbol, all S used equally).
    Maximising it is the information term of Eccles et al. (2019)'s positive signalling.
    """
    log_probs = torch.log_softmax(logits.reshape(-1, logits.shape[-1]), dim=-1)
    probs = log_probs.exp()
    conditional = -(probs * log_probs).sum(-1).mean()
    mean = probs.mean(0)
    marginal = -(mean * torch.log(mean.clamp_min(1e-12))).sum()
    return marginal - conditional


def listening_bonus(logits: Tensor, counterfactual: Tensor, active: Tensor | None = None) -> Tensor:
    """Mean total-variation distance between the move policies of ``logits`` (..., A) and
    of ``counterfactual`` (the same inputs with other received messages), in [0, 1].

    The gradient reaches ``logits`` only: raising the bonus makes the policy depend on
    its messages, not the counterfactual move towards it. ``active`` (...) averages over
    the steps where the move mattered. Eccles et al. (2019)'s positive listening.
    """
    distance = 0.5 * (torch.softmax(logits, -1) - torch.softmax(counterfactual.detach(), -1))
    return masked_mean(distance.abs().sum(-1), active)
