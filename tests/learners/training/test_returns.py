"""A3C kernels: n-step returns, advantages, the actor-critic loss."""

from __future__ import annotations

import math

import pytest
import torch

from learners.training.returns import (
    actor_critic_loss,
    advantages,
    listening_bonus,
    n_step_returns,
    signalling_bonus,
)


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


def test_gae_bootstraps_truncation_from_the_final_value_and_not_termination():
    from learners.training.returns import gae

    rewards = torch.tensor([[0.0, 0.0], [1.0, 1.0]])  # two copies, two steps
    values = torch.tensor([[0.5, 0.5], [0.5, 0.5]])
    # Copy 0 truncates at step 1 (final observation worth 2.0), copy 1 terminates there.
    next_values = torch.tensor([[0.5, 0.5], [2.0, 2.0]])
    terminated = torch.tensor([[0.0, 0.0], [0.0, 1.0]])
    done = torch.tensor([[0.0, 0.0], [1.0, 1.0]])
    adv = gae(rewards, values, next_values, terminated, done, gamma=0.9, lam=1.0)
    assert adv[1, 0].item() == pytest.approx(1.0 + 0.9 * 2.0 - 0.5)
    assert adv[1, 1].item() == pytest.approx(1.0 - 0.5)
    # λ = 1: A_0 = δ_0 + γ A_1
    assert adv[0, 0].item() == pytest.approx(0.9 * 0.5 - 0.5 + 0.9 * adv[1, 0].item())


def test_gae_with_lambda_one_matches_n_step_returns():
    from learners.training.returns import gae

    g = torch.Generator().manual_seed(0)
    rewards = torch.rand(6, 3, generator=g)
    values = torch.rand(6, 3, generator=g)
    bootstrap = torch.rand(3, generator=g)
    dones = (torch.rand(6, 3, generator=g) > 0.7).float()
    next_values = torch.cat([values[1:], bootstrap[None]])
    adv = gae(rewards, values, next_values, dones, dones, gamma=0.95, lam=1.0)
    expected = n_step_returns(rewards, dones, bootstrap, 0.95) - values
    assert torch.allclose(adv, expected, atol=1e-6)


def test_masked_actor_loss_ignores_inactive_steps():
    logits = torch.zeros(2, 1, 4, requires_grad=True)
    actions = torch.zeros(2, 1, dtype=torch.long)
    weights = torch.tensor([[1.0], [5.0]])
    active = torch.tensor([[True], [False]])
    loss = actor_critic_loss(logits, actions, torch.zeros(2, 1), torch.zeros(2, 1), weights, active)
    loss.policy.backward()
    assert logits.grad[1].abs().sum() == 0 and logits.grad[0].abs().sum() > 0


def test_running_scale_keeps_quiet_rollouts_quiet():
    from learners.training.returns import RunningScale

    scale = RunningScale(decay=0.9)
    loud = torch.full((4, 8, 2), 10.0)
    first = scale(loud)
    assert torch.allclose(first, torch.ones_like(first))  # bias-corrected: unit size at once
    quiet = scale(torch.full((4, 8, 2), 0.01))
    assert quiet.abs().max() < 0.01  # per-rollout normalisation would blow this up to 1
    with pytest.raises(ValueError, match="decay"):
        RunningScale(decay=1.0)


def test_signalling_bonus_is_the_information_of_symbol_and_state():
    symbols = 8
    uniform = torch.zeros(5, 3, symbols)
    assert float(signalling_bonus(uniform)) == pytest.approx(0.0, abs=1e-6)
    same = torch.full((4, symbols), -30.0)
    same[:, 2] = 30.0  # every state sends symbol 2: no information
    assert float(signalling_bonus(same)) == pytest.approx(0.0, abs=1e-5)
    named = torch.full((symbols, symbols), -30.0)
    named[torch.arange(symbols), torch.arange(symbols)] = 30.0  # each state its own symbol
    assert float(signalling_bonus(named)) == pytest.approx(math.log(symbols), abs=1e-5)
    halves = torch.full((2, 2, symbols), -30.0)  # (T, B, S): two symbols, each half the time
    halves[0, :, 0] = 30.0
    halves[1, :, 5] = 30.0
    assert float(signalling_bonus(halves)) == pytest.approx(math.log(2), abs=1e-5)


def test_ascending_the_signalling_bonus_makes_states_name_different_symbols():
    torch.manual_seed(0)
    logits = (0.01 * torch.randn(6, 4)).requires_grad_()
    start = float(signalling_bonus(logits.detach()))
    optimizer = torch.optim.SGD([logits], lr=1.0)
    for _ in range(300):
        optimizer.zero_grad()
        (-signalling_bonus(logits)).backward()
        optimizer.step()
    assert start < 0.01
    assert float(signalling_bonus(logits.detach())) > 0.9 * math.log(4)  # 6 states onto 4 symbols
    assert len(set(logits.argmax(-1).tolist())) == 4


def test_listening_bonus_is_the_distance_to_the_counterfactual_moves():
    logits = torch.tensor([[10.0, -10.0, -10.0, -10.0], [0.0, 0.0, 0.0, 0.0]], requires_grad=True)
    other = torch.tensor([[-10.0, 10.0, -10.0, -10.0], [0.0, 0.0, 0.0, 0.0]], requires_grad=True)
    # row 0: a different move for other messages (distance ~1); row 1: the same policy (0)
    assert listening_bonus(logits, other).item() == pytest.approx(0.5, abs=1e-4)
    active = torch.tensor([True, False])
    assert listening_bonus(logits, other, active).item() == pytest.approx(1.0, abs=1e-4)
    listening_bonus(logits, other).backward()
    assert other.grad is None  # the counterfactual is a target, not trained
    assert logits.grad is not None
