"""CI-sized A3C and PPO runs with two robots learn: each ends clearly better than untrained.

Small enough for CI (about 40 s on one core) and sharp enough to fail when learning
breaks: a sign error in the advantages, a loss that does not reach the network, a
broken team reward or bootstrap each leave the team at its untrained level.
"""

import pytest
import torch

from learners.evaluation.batch import evaluate_batch
from learners.networks.policy import make_policies
from learners.training.a3c import train
from learners.training.config import TrainSpec
from mjnav.world.config import NavConfig

TRAINERS = {
    "a3c": {"t_max": 8, "total_steps": 160_000, "lr": 3e-3},
    # PPO reuses each rollout for 4 × 4 updates: fewer steps reach the same level
    "ppo": {
        "algorithm": "ppo",
        "epochs": 4,
        "minibatches": 4,
        "t_max": 16,
        "total_steps": 60_000,
        "lr": 1e-3,
    },
}


@pytest.mark.parametrize("trainer", sorted(TRAINERS))
def test_two_robots_learn_to_reach_the_goal(tmp_path, trainer):
    # 7×7 open maze, two robots, 20 steps: the goal is nearly always in the 7×7 view,
    # so a reactive team can learn to walk to it; random moves arrive together rarely.
    env = NavConfig(size=7, density=0.0, n_agents=2, max_steps=20)
    spec = TrainSpec.build(
        env,
        {
            "abstractor": "none",
            "encoder_layers": 1,
            "hidden": 8,
            "num_bases": 2,
            "core": "none",
            "core_size": 32,
            "head_hidden": 32,
        },
        {
            "workers": 1,
            "envs_per_worker": 32,
            "eval_every": TRAINERS[trainer]["total_steps"],
            "eval_episodes": 300,
            "seed": 0,
            **TRAINERS[trainer],
        },
    )
    row = train(spec, tmp_path, quiet=True)
    torch.manual_seed(spec.a3c.seed)  # the untrained weights, as training started from them
    before = evaluate_batch(make_policies(spec.policy), env, 300, seed=spec.a3c.eval_seed)
    assert row["team_success"] > before["team_success"].mean + 0.15, (row, before)
    assert row["spl"] > before["spl"].mean + 0.1
