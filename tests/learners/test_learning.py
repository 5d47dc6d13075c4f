"""A tiny A3C run learns: it ends clearly better than the untrained (uniform) policy."""

import torch

from learners.a3c import train
from learners.a3c_config import TrainSpec
from learners.batch_eval import evaluate_batch
from learners.policy import make_policies
from mjnav.config import NavConfig


def test_tiny_training_run_beats_random(tmp_path):
    # 7×7 open maze, one robot, 12 steps: the goal is always in the 7×7 view, so a
    # reactive policy can learn to walk to it in a few hundred updates.
    env = NavConfig(size=7, density=0.0, n_agents=1, max_steps=12)
    spec = TrainSpec.build(
        env,
        {"abstractor": "none", "encoder_layers": 1, "hidden": 16, "core": "none",
         "core_size": 32, "head_hidden": 32, "post_layers": 0},
        {"workers": 1, "envs_per_worker": 16, "t_max": 5, "total_steps": 64_000,
         "eval_every": 64_000, "eval_episodes": 200, "lr": 3e-3, "seed": 0},
    )  # fmt: skip
    row = train(spec, tmp_path, quiet=True)
    torch.manual_seed(spec.a3c.seed)  # the untrained weights, as training started from them
    before = evaluate_batch(make_policies(spec.policy), env, 200, seed=spec.a3c.eval_seed)
    assert row["updates"] >= 500
    assert row["team_success"] > before["team_success"].mean + 0.15
    assert row["spl"] > before["spl"].mean + 0.1
