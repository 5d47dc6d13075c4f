"""A3C kernels: n-step returns, advantages, the actor-critic loss."""

from __future__ import annotations

import math

import pytest
import torch

from learners.returns import actor_critic_loss, advantages, n_step_returns


def test_returns_discount_and_bootstrap():
    rewards = torch.tensor([[1.0], [0.0], [2.0]])
    dones = torch.zeros(3, 1)
    returns = n_step_returns(rewards, dones, torch.tensor([10.0]), gamma=0.5)
    assert returns.flatten().tolist() == [
        1 + 0.5 * (0 + 0.5 * (2 + 0.5 * 10)),
        0 + 0.5 * (2 + 5),
        2 + 5,
    ]


def test_returns_stop_at_episode_ends():
    rewards = torch.tensor([[1.0, 1.0], [1.0, 1.0]])
    dones = torch.tensor([[0.0, 1.0], [1.0, 0.0]])
    returns = n_step_returns(rewards, dones, torch.tensor([100.0, 100.0]), gamma=0.9)
    assert returns[:, 0].tolist() == pytest.approx([1.9, 1.0])  # ended at t=1: no bootstrap
    assert returns[:, 1].tolist() == pytest.approx([1.0, 91.0])  # ended at t=0, then bootstraps


def test_returns_reject_bad_inputs():
    with pytest.raises(ValueError, match="gamma"):
        n_step_returns(torch.zeros(2, 1), torch.zeros(2, 1), torch.zeros(1), gamma=1.5)
    with pytest.raises(ValueError, match="bootstrap"):
        n_step_returns(torch.zeros(2, 1), torch.zeros(2, 1), torch.zeros(3), gamma=0.9)


def test_advantages_are_detached():
    values = torch.tensor([1.0, 2.0], requires_grad=True)
    adv = advantages(torch.tensor([3.0, 1.0]), values)
    assert adv.tolist() == [2.0, -1.0] and not adv.requires_grad


def test_actor_critic_loss_terms():
    logits = torch.zeros(1, 1, 4, requires_grad=True)
    values = torch.tensor([[0.5]], requires_grad=True)
    loss = actor_critic_loss(logits, torch.tensor([[2]]), values, torch.tensor([[1.5]]))
    assert loss.policy.item() == pytest.approx(math.log(4) * 1.0)  # -log(1/4) · A, A = 1
    assert loss.value.item() == pytest.approx(0.5)
    assert loss.entropy.item() == pytest.approx(math.log(4))
    loss.total(0.5, 0.01).backward()
    assert logits.grad[0, 0, 2] < 0  # a positive advantage makes the taken action likelier
    assert values.grad.item() == pytest.approx(-0.5)
