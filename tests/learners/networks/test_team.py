"""A team's decision step on the batch backend, and the trained team in ``evaluate``."""

from __future__ import annotations

import copy

import numpy as np
import torch

import mjnav
from learners.evaluation.agent import PolicyAgent
from learners.evaluation.evaluate import evaluate
from learners.networks.policy import PolicyConfig, make_policies, set_greedy
from learners.networks.team import team_step
from mjnav.envs.batch import BatchGridWorld
from mjnav.world.config import NavConfig

torch.set_num_threads(1)
ENV = NavConfig(size=(9, 9), view=5, comm_bits=3, max_steps=12)
POLICY = PolicyConfig(view=5, comm_bits=3, hidden=8, encoder_layers=2, core_size=16, head_hidden=8)


def test_two_steps_on_the_batch_backend_connect_sender_and_receiver():
    torch.manual_seed(0)
    policies = make_policies(POLICY)
    env = BatchGridWorld(ENV, num_envs=3)
    obs = env.reset(0)
    hidden = [p.initial_state(3) for p in policies]
    first = team_step(policies, obs, hidden, None, ENV.size)
    bits = torch.stack([o.message_bits for o in first], 1).detach().numpy().astype(np.uint8)
    result = env.step(np.zeros((3, 2), np.int64), bits)
    sent = [o.message_bits for o in first]
    second = team_step(policies, result.obs, [o.hidden for o in first], sent, ENV.size)
    assert [o.move_logits.shape for o in second] == [(3, 4), (3, 4)]
    second[1].move_value.sum().backward()  # robot_1's critic, one step later
    assert policies[0].message_head.policy.weight.grad.abs().sum() > 0


def test_a_shared_policy_runs_the_team_as_one_batch_with_the_same_outputs():
    import dataclasses

    torch.manual_seed(0)
    config = dataclasses.replace(POLICY, share_parameters=True, abstractor="none", core="gru")
    policies = make_policies(config).eval()
    set_greedy(policies, True)  # greedy messages: no noise to draw
    assert policies[0] is policies[1]
    assert len(list(policies.parameters())) == len(list(policies[0].parameters()))
    env = BatchGridWorld(ENV, num_envs=3)
    obs = env.reset(0)
    hidden = [p.initial_state(3) for p in policies]
    team = team_step(policies, obs, hidden, None, ENV.size)
    alone = team_step([policies[0], copy.deepcopy(policies[0])], obs, hidden, None, ENV.size)
    for shared, single in zip(team, alone, strict=True):
        assert torch.allclose(shared.move_logits, single.move_logits, atol=1e-6)
        assert torch.allclose(shared.hidden, single.hidden, atol=1e-6)
        assert torch.equal(shared.message_bits, single.message_bits)
    # The agent id is an input: the two agents' logits differ on the same tiles.
    same = dataclasses.replace(obs, tiles=np.repeat(obs.tiles[:, :1], 2, axis=1))
    out = team_step(policies, same, hidden, None, ENV.size)
    assert not torch.allclose(out[0].move_logits, out[1].move_logits)


def test_policy_agent_plays_evaluation_episodes():
    torch.manual_seed(0)
    policies = make_policies(POLICY).eval()
    env = mjnav.parallel_env(config=ENV)

    def play(generator_seed: int) -> dict:
        agent = PolicyAgent(
            policies,
            env.possible_agents,
            ENV.size,
            greedy=False,
            generator=torch.Generator().manual_seed(generator_seed),
        )
        return evaluate(env, agent, episodes=4, seed=0)

    results = play(0)
    assert all(estimate.n == 4 for estimate in results.values())
    # An episode ends before the time limit only when the whole team has arrived.
    for length, success in zip(
        results["episode_length"].values, results["team_success"].values, strict=True
    ):
        assert 1 <= length <= ENV.max_steps and success in (0.0, 1.0)
        assert success == 1.0 or length == ENV.max_steps
    # The agent's sampling draws from its own generator: the same seed, the same episodes.
    assert {m: e.values for m, e in play(0).items()} == {m: e.values for m, e in results.items()}


def test_truncated_copies_bootstrap_from_their_final_observation():
    """collect() records V(final obs) for copies the time limit cut, zeros elsewhere."""
    from learners.training.config import TrainSpec
    from learners.training.worker import collect, start_worker

    env_cfg = NavConfig(size=7, density=0.0, max_steps=3, comm_bits=2)
    spec = TrainSpec.build(
        env_cfg,
        {"abstractor": "none", "encoder_layers": 1, "hidden": 8, "core_size": 8, "head_hidden": 8},
        {"envs_per_worker": 4, "t_max": 3},
    )
    env, local, state = start_worker(spec, 0)
    with torch.no_grad():
        rollout = collect(local, env, state, 3)
    truncated = rollout.truncated[-1]
    assert truncated.any()
    final = rollout.final_values[-1]
    assert (final[truncated].abs() > 0).all()
    assert (final[~truncated] == 0).all() and all((v == 0).all() for v in rollout.final_values[:-1])


def test_the_last_move_reaches_the_policy_and_collect_carries_it():
    """team_step feeds the previous move; collect() keeps it per copy, -1 after a reset."""
    import dataclasses

    from learners.training.config import TrainSpec
    from learners.training.worker import collect, start_worker

    torch.manual_seed(0)
    config = dataclasses.replace(POLICY, observe_last_move=True)
    policies = make_policies(config).eval()
    set_greedy(policies, True)  # greedy abstraction and messages: no noise
    env = BatchGridWorld(ENV, num_envs=2)
    obs = env.reset(0)
    hidden = [p.initial_state(2) for p in policies]
    with torch.no_grad():
        start = team_step(policies, obs, hidden, None, ENV.size)
        moved = team_step(
            policies, obs, hidden, None, ENV.size, last_moves=np.array([[1, 3], [0, 2]])
        )
        again = team_step(policies, obs, hidden, None, ENV.size, last_moves=np.full((2, 2), -1))
    assert not torch.allclose(start[0].move_logits, moved[0].move_logits)
    assert torch.equal(start[0].move_logits, again[0].move_logits)  # -1: nothing moved yet

    env_cfg = NavConfig(size=7, density=0.0, max_steps=3)
    spec = TrainSpec.build(
        env_cfg,
        {
            "abstractor": "none",
            "encoder_layers": 1,
            "hidden": 8,
            "core_size": 8,
            "head_hidden": 8,
            "observe_last_move": True,
        },
        {"envs_per_worker": 4, "t_max": 4},
    )
    env, local, state = start_worker(spec, 0)
    with torch.no_grad():
        rollout = collect(local, env, state, 4)
    assert (rollout.last_moves[0] == -1).all()
    for t in range(1, 4):
        done = rollout.terminated[t - 1] | rollout.truncated[t - 1]
        expected = np.where(done[:, None], -1, rollout.moves[t - 1].numpy())
        assert np.array_equal(rollout.last_moves[t], expected)
    assert (rollout.last_moves[3][rollout.truncated[2]] == -1).all()  # max_steps 3 cut them


def test_the_told_goal_reaches_the_policies_inputs_through_the_batch_env():
    import dataclasses

    from learners.training.config import TrainSpec

    env_config = dataclasses.replace(ENV, goal_known_by=(0,))
    spec = TrainSpec.build(env_config, {"hidden": 8, "encoder_layers": 2})
    assert spec.policy.goal_known_by == (0,)
    plain = make_policies(dataclasses.replace(spec.policy, goal_known_by=()))
    policies = make_policies(spec.policy).eval()
    set_greedy(policies, True)
    first = policies[0].trunks[0].torso[0].in_features
    assert first == plain[0].trunks[0].torso[0].in_features + 3  # told flag and cell
    env = BatchGridWorld(env_config, num_envs=3)
    obs = env.reset(0)
    assert obs.goal[:, 0].tolist() == env.goals.tolist() and (obs.goal[:, 1] == -1).all()
    hidden = [p.initial_state(3) for p in policies]
    out = team_step(policies, obs, hidden, None, ENV.size)
    moved = obs.goal.copy()
    moved[:, 0] = (moved[:, 0] + 1) % 7 + 1  # another interior cell
    other = team_step(policies, dataclasses.replace(obs, goal=moved), hidden, None, ENV.size)
    assert not torch.allclose(out[0].move_logits, other[0].move_logits)
    with torch.no_grad():
        results = evaluate(
            mjnav.parallel_env(config=env_config),
            PolicyAgent(policies, [f"robot_{i}" for i in range(2)], ENV.size, greedy=True),
            episodes=2,
            seed=0,
        )
    assert results["team_success"].n == 2
