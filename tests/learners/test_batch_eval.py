"""The batched evaluator plays the same episodes as the sequential one."""

import pytest
import torch

import mjnav
from learners.a3c_config import TrainSpec
from learners.acting import PolicyAgent
from learners.batch_eval import evaluate_batch
from learners.evaluate import evaluate
from learners.policy import make_policies
from mjnav.config import NavConfig


@pytest.mark.parametrize("abstractor", ["none", "mlp"])
def test_greedy_batch_evaluation_equals_the_sequential_one(abstractor):
    torch.manual_seed(0)
    env_cfg = NavConfig(size=7, density=0.15, max_steps=30, comm_bits=3)
    spec = TrainSpec.build(
        env_cfg,
        {
            "abstractor": abstractor,
            "encoder_layers": 1,
            "hidden": 8,
            "core_size": 16,
            "head_hidden": 16,
        },
    )
    policies = make_policies(spec.policy).eval()
    batched = evaluate_batch(policies, env_cfg, 12, seed=40, greedy=True, chunk=5)
    env = mjnav.parallel_env("grid", config=env_cfg)
    sequential = evaluate(
        env, PolicyAgent(policies, env.possible_agents, env_cfg.size, True), 12, seed=40
    )
    assert batched == sequential
    assert batched["timeout"].mean > 0.0 or batched["team_success"].mean > 0.0


def test_episode_count_is_checked():
    policies = make_policies(TrainSpec.build(NavConfig(size=7)).policy)
    with pytest.raises(ValueError, match="episodes"):
        evaluate_batch(policies, NavConfig(size=7), 0)
