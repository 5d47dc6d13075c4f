"""The batched evaluator plays the same episodes as the sequential one."""

import pytest
import torch

import mjnav
from learners.evaluation.agent import PolicyAgent
from learners.evaluation.batch import evaluate_batch
from learners.evaluation.evaluate import evaluate
from learners.networks.policy import make_policies
from learners.training.config import TrainSpec
from mjnav.world.config import NavConfig


@pytest.mark.parametrize(
    ("abstractor", "core", "size", "density", "last_move"),
    [
        ("none", "none", 7, 0.15, False),
        ("mlp", "none", 7, 0.15, True),
        ("none", "gru", 7, 0.15, False),
        ("none", "gru", 5, 0.0, False),
        ("none", "none", 5, 0.0, True),
    ],
)
def test_greedy_batch_evaluation_equals_the_sequential_one(
    abstractor, core, size, density, last_move
):
    # Seed 5 gives the 5×5 GRU case an untrained policy of which one episode ends early.
    torch.manual_seed(5 if size == 5 else 0)
    env_cfg = NavConfig(size=size, density=density, max_steps=30, comm_bits=3)
    spec = TrainSpec.build(
        env_cfg,
        {
            "abstractor": abstractor,
            "encoder_layers": 1,
            "hidden": 8,
            "core_size": 16,
            "head_hidden": 16,
            "core": core,
            "observe_last_move": last_move,
        },
    )
    policies = make_policies(spec.policy).eval()
    batched = evaluate_batch(policies, env_cfg, 12, seed=40, greedy=True, batch=5)
    env = mjnav.parallel_env("grid", config=env_cfg)
    sequential = evaluate(
        env, PolicyAgent(policies, env.possible_agents, env_cfg.size, True), 12, seed=40
    )
    assert batched == sequential
    if size == 5 and core == "gru":  # episodes of uneven length: the evaluated subset shrank
        assert batched["episode_length"].ci95 > 0.0
    assert batched["timeout"].mean > 0.0 or batched["team_success"].mean > 0.0


def test_episode_count_is_checked():
    policies = make_policies(TrainSpec.build(NavConfig(size=7)).policy)
    with pytest.raises(ValueError, match="episodes"):
        evaluate_batch(policies, NavConfig(size=7), 0)


def test_sampled_evaluation_samples_the_abstraction_and_follows_its_generator():
    # An MLP abstractor at keep probability 1/2: the sampled masks change what the
    # policy sees, so the move distribution, and the episodes, depend on the draws.
    torch.manual_seed(0)
    env_cfg = NavConfig(size=7, density=0.15, max_steps=30, comm_bits=3)
    policy = {
        "abstractor": "mlp",
        "encoder_layers": 1,
        "hidden": 8,
        "core_size": 16,
        "head_hidden": 16,
    }
    policies = make_policies(TrainSpec.build(env_cfg, policy).policy).eval()
    for p in policies:
        torch.nn.init.zeros_(p.perception.abstractor.out.bias)
    play = lambda greedy, seed: evaluate_batch(  # noqa: E731
        policies, env_cfg, 16, seed=40, greedy=greedy, generator=torch.Generator().manual_seed(seed)
    )
    assert play(False, 1) == play(False, 1)  # reproducible from the generator
    assert play(False, 1) != play(False, 2)
    assert play(True, 1) == play(True, 2)  # greedy: no draw at all
    assert not policies[0].perception.abstractor.sampling
    play(False, 1)
    assert policies[0].perception.abstractor.sampling  # each evaluation sets its own mode
