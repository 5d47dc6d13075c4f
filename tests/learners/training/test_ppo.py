"""PPO's batched replay and targets against step-by-step references."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners.networks.team import TeamCarry
from learners.training import ppo
from learners.training.config import TrainSpec
from learners.training.rollout import collect, time_major, values_of
from learners.training.worker import start_worker
from mjnav.world.config import NavConfig


def stepwise_replay(policies, rollout, copies, size):
    """The reference: the team stepped through the recorded observations one step at a
    time, perception included, each agent's outputs stacked time-major as ``ppo.replay``'s."""
    start = TeamCarry(
        list(rollout.start_hidden), rollout.start_sent, ~rollout.active[0], rollout.last_moves[0]
    )
    team = start.take(torch.from_numpy(copies))
    steps = []
    for t, obs in enumerate(rollout.observations):
        team.arrived, team.last_moves = ~rollout.active[t][copies], rollout.last_moves[t][copies]
        outputs = team.act(policies, obs.take(copies), size)
        team.remember(outputs, rollout.terminated[t][copies] | rollout.truncated[t][copies])
        steps.append(outputs)
    return [time_major([step[i] for step in steps]) for i in range(len(policies))]


def small_spec(core: str, bits: int, shared: bool, **env) -> TrainSpec:
    return TrainSpec.build(
        # 6-step episodes in 8-step rollouts: episodes end and restart inside the replay
        NavConfig(size=7, max_steps=6, comm_bits=bits, **env),
        {
            "abstractor": "none",
            "encoder_layers": 2,
            "hidden": 8,
            "num_bases": 2,
            "core": core,
            "core_size": 8,
            "head_hidden": 8,
            "share_parameters": shared,
            "observe_last_move": True,
        },
        {"envs_per_worker": 5, "t_max": 8, "algorithm": "ppo", "advantage_norm": "batch"},
    )


def rollout_for(spec: TrainSpec, rollouts: int = 2):
    env, local, state = start_worker(spec, 3)
    with torch.no_grad():
        for _ in range(rollouts):  # the second starts from carried state and sent bits
            state.detach()
            rollout = collect(local, env, state, spec.a3c.t_max)
        last = state.team.act(local, state.obs, spec.env.size)
    return local, rollout, state, last


@pytest.mark.parametrize("shared", [False, True])
@pytest.mark.parametrize("bits", [0, 3])
@pytest.mark.parametrize("core", ["none", "gru"])
def test_the_batched_replay_gives_the_stepwise_outputs_loss_and_gradients(
    core, bits, shared, monkeypatch
):
    spec = small_spec(core, bits, shared)
    local, rollout, state, last = rollout_for(spec)
    targets = ppo.rollout_targets(rollout, last, state, spec)
    copies = np.array([0, 2, 3])

    def run(replay):
        monkeypatch.setattr(ppo, "replay", replay)
        torch.manual_seed(11)  # the same message noise, drawn in the same order
        loss, info = ppo.minibatch_loss(local, rollout, copies, targets, spec, 0.0)
        local.zero_grad(set_to_none=True)
        loss.backward()
        grads = {n: p.grad.clone() for n, p in local.named_parameters() if p.grad is not None}
        return loss, grads

    batched = ppo.replay(local, rollout, copies, spec.env.size)
    stepwise = stepwise_replay(local, rollout, copies, spec.env.size)
    for mine, theirs in zip(batched, stepwise, strict=True):
        assert mine.move_logits.shape == (spec.a3c.t_max, len(copies), 4)
        torch.testing.assert_close(mine.move_logits, theirs.move_logits)
        torch.testing.assert_close(mine.move_value, theirs.move_value)
        torch.testing.assert_close(mine.abstraction_loss.mean(), theirs.abstraction_loss.mean())
        if core == "gru":
            torch.testing.assert_close(mine.hidden, theirs.hidden)
        if bits:
            torch.testing.assert_close(mine.message_logits, theirs.message_logits)
    batched_loss, batched_grads = run(ppo.replay)
    stepwise_loss, stepwise_grads = run(stepwise_replay)
    torch.testing.assert_close(batched_loss, stepwise_loss)
    assert batched_grads.keys() == stepwise_grads.keys()
    # A feed-forward team with a channel draws its message noise in another order and
    # cuts the channel's gradient after one hop: there only the move network (which no
    # message depends on) must match; everywhere else every gradient.
    compared = [
        name for name in batched_grads if core == "gru" or bits == 0 or ".trunks.0." in f".{name}"
    ]
    assert compared
    for name in compared:
        torch.testing.assert_close(batched_grads[name], stepwise_grads[name], rtol=1e-4, atol=1e-6)


def test_the_batched_replay_carries_the_told_goal_cell():
    spec = small_spec("gru", 3, False, goal_known_by=(1,), goal_seen_by=(0,))
    local, rollout, _, _ = rollout_for(spec)
    assert all(obs.goal is not None for obs in rollout.observations)
    copies = np.array([0, 1, 4])
    batched = ppo.replay(local, rollout, copies, spec.env.size)
    stepwise = stepwise_replay(local, rollout, copies, spec.env.size)
    for mine, theirs in zip(batched, stepwise, strict=True):
        torch.testing.assert_close(mine.move_logits, theirs.move_logits)
        torch.testing.assert_close(mine.message_logits, theirs.message_logits)
    blind = [obs.take(np.arange(5)) for obs in rollout.observations]
    for obs in blind:
        obs.goal[:] = -1  # nobody told: robot 1's inputs change
    rollout.observations[:] = blind
    other = ppo.replay(local, rollout, copies, spec.env.size)
    assert not torch.allclose(other[1].move_logits, batched[1].move_logits)
    torch.testing.assert_close(other[0].move_logits, batched[0].move_logits)


def test_a_replay_with_another_policy_gives_other_outputs():
    """The equality above is not vacuous: the replay reads the policy it is given."""
    spec = small_spec("none", 0, False)
    local, rollout, _, _ = rollout_for(spec, 1)
    copies = np.arange(5)
    before = ppo.replay(local, rollout, copies, spec.env.size)
    with torch.no_grad():
        for p in local.parameters():
            p.add_(0.5)
    after = ppo.replay(local, rollout, copies, spec.env.size)
    assert not torch.allclose(before[0].move_logits, after[0].move_logits)


def test_the_targets_are_the_stepwise_gae_of_the_team_reward():
    """Returns = GAE + V over the rollout, computed copy by copy with a plain loop:
    terminations cut the bootstrap, truncations bootstrap from the final observation."""
    spec = small_spec("none", 3, True)
    local, rollout, state, last = rollout_for(spec)
    targets = ppo.rollout_targets(rollout, last, state, spec)
    cfg = spec.a3c
    values = np.stack([values_of(out).numpy() for out in rollout.outputs])  # (T, B, N, 2)
    bootstrap = values_of(last).numpy()
    finals = np.stack([v.numpy() for v in rollout.final_values])
    rewards = np.stack(rollout.rewards).sum(-1)  # the team reward, every agent's
    t_max, copies, agents, _ = values.shape
    ended = 0
    for b in range(copies):
        for i in range(agents):
            for k in range(2):
                running = 0.0
                for t in reversed(range(t_max)):
                    terminated, truncated = rollout.terminated[t][b], rollout.truncated[t][b]
                    ended += int(terminated or truncated)
                    if truncated:
                        following = finals[t, b, i, k]
                    elif t + 1 < t_max:
                        following = values[t + 1, b, i, k]
                    else:
                        following = bootstrap[b, i, k]
                    delta = rewards[t, b] - values[t, b, i, k]
                    if not terminated:
                        delta += cfg.gamma * following
                    done = terminated or truncated
                    running = delta + (0.0 if done else cfg.gamma * cfg.gae_lambda * running)
                    expected = running + values[t, b, i, k]
                    assert targets["returns"][t, b, i, k].item() == pytest.approx(
                        expected, abs=1e-5
                    )
    assert ended > 0  # the rollout crossed episode ends


@pytest.mark.parametrize(("first", "then"), [("a3c", "ppo"), ("ppo", "a3c")])
def test_a_run_resumes_across_trainers(tmp_path, first, then):
    """The trainers share the run directory, models and shared Adam: a run started under
    one continues under the other, counters and curve included."""
    from learners.training.a3c import train
    from learners.training.checkpoint import load_checkpoint

    def spec(algorithm: str, total: int) -> TrainSpec:
        return TrainSpec.build(
            NavConfig(size=7, view=5, comm_bits=2, max_steps=20),
            {"hidden": 8, "encoder_layers": 2, "core_size": 16, "head_hidden": 8},
            {
                "algorithm": algorithm,
                "minibatches": 2,
                "workers": 1,
                "envs_per_worker": 2,
                "t_max": 10,
                "total_steps": total,
                "eval_every": 200,
                "eval_episodes": 2,
                "max_restarts": 0,
            },
        )

    train(spec(first, 400), tmp_path, quiet=True)
    before = load_checkpoint(tmp_path / "checkpoint.pt")
    train(spec(then, 600), tmp_path, quiet=True)
    after = load_checkpoint(tmp_path / "checkpoint.pt")
    assert before["counters"]["step"] == 400 and after["counters"]["step"] == 600
    assert after["counters"]["generation"] == 1
    # the resumed run trained on: its weights moved from the first run's
    moved = [
        not torch.equal(a, b)
        for a, b in zip(before["models"].values(), after["models"].values(), strict=True)
        if a.is_floating_point()
    ]
    assert any(moved)
