"""EnvBatch (PettingZoo envs behind the batch interface) and A3C on the MuJoCo backend."""

import numpy as np
import pytest
import torch

from learners.networks.policy import make_policies
from learners.training.a3c import train
from learners.training.checkpoint import load_checkpoint
from learners.training.config import TrainSpec
from mjnav.envs.batch import BatchGridWorld
from mjnav.envs.vector import EnvBatch
from mjnav.world.config import NavConfig


@pytest.mark.parametrize(
    "options",
    [{}, {"goal_seen_by": (1,), "goal_known_by": (0,), "max_steps_factor": 1.5}],
)
def test_env_batch_matches_the_numpy_batch_step_by_step(options):
    cfg = NavConfig(size=7, max_steps=15, comm_bits=2, **options)
    a, b = BatchGridWorld(cfg, 3), EnvBatch(cfg, 3, "grid", {})
    oa, ob = a.reset([5, 6, 7]), b.reset([5, 6, 7])
    rng = np.random.default_rng(0)
    ended = 0
    for _ in range(40):
        assert np.array_equal(oa.tiles, ob.tiles) and np.array_equal(oa.messages, ob.messages)
        assert (oa.goal is None and ob.goal is None) or np.array_equal(oa.goal, ob.goal)
        moves = rng.integers(0, 4, (3, 2))
        bits = rng.integers(0, 2, (3, 2, 2)).astype(np.uint8)
        sa, sb = a.step(moves, bits), b.step(moves, bits)
        for key in (
            "rewards",
            "terminated",
            "truncated",
            "cells",
            "collisions",
            "reached_goal",
            "path_length",
            "shortest_path",
            "episode_steps",
            "done",
        ):
            assert np.array_equal(getattr(sa, key), getattr(sb, key)), key
        ended += len(sa.done)
        oa, ob = sa.obs, sb.obs
    assert ended > 0


def test_a3c_trains_on_the_mujoco_backend(tmp_path):
    spec = TrainSpec.build(
        NavConfig(size=7, density=0.0, max_steps=10),
        {
            "abstractor": "none",
            "encoder_layers": 1,
            "hidden": 8,
            "core_size": 16,
            "head_hidden": 16,
        },
        {
            "workers": 1,
            "envs_per_worker": 2,
            "t_max": 4,
            "total_steps": 16,
            "eval_every": 16,
            "eval_episodes": 2,
            "lr": 1e-3,
        },
        backend="mujoco",
        physics={"perception": "camera"},
    )
    torch.manual_seed(0)
    row = train(spec, tmp_path, quiet=True)
    assert row["step"] >= 16
    torch.manual_seed(
        spec.a3c.seed
    )  # the initial weights, as learners.training.supervisor.build draws them
    initial = make_policies(spec.policy).state_dict()
    trained = load_checkpoint(tmp_path / "checkpoint.pt")["models"]
    assert any(not torch.equal(initial[k], trained[k]) for k in initial)
    assert TrainSpec.from_dict(spec.to_dict()) == spec
