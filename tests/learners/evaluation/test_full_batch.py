"""The batched evaluation keeps its batch full and its results do not depend on its size."""

from pathlib import Path

import numpy as np
import pytest
import torch

from learners.evaluation.batch import evaluate_batch, evaluate_chunked
from learners.networks.noise import RowNoise, categorical, uniform, uniform_like
from learners.networks.policy import make_policies
from learners.training.config import TrainSpec
from mjnav.experiments.training import load_trained
from mjnav.world.config import NavConfig

ENV = NavConfig(size=7, density=0.15, max_steps=20, comm_bits=3)
SMALL = {"encoder_layers": 2, "hidden": 8, "core_size": 16, "head_hidden": 16}
QUICKSTART = Path(__file__).resolve().parents[3] / "results/quickstart/runs/default/seed_0"


@pytest.fixture(autouse=True)
def one_thread():
    """Small forward passes: a second thread only waits on the first (10× slower on a
    busy machine)."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    yield
    torch.set_num_threads(threads)


def small_policies(**policy):
    torch.manual_seed(0)
    models = make_policies(TrainSpec.build(ENV, {**SMALL, **policy}).policy).eval()
    for p in models:  # keep probability 1/2: the keep decisions change what is seen
        if policy.get("abstractor") == "mlp":
            torch.nn.init.zeros_(p.perception.abstractor.out.bias)
    return models


@pytest.mark.parametrize(
    ("policy", "options"),
    [
        ({"abstractor": "mlp"}, {}),
        ({"abstractor": "mlp", "share_parameters": True, "core": "gru"}, {}),
        ({"abstractor": "mlp"}, {"mask": "random"}),
        ({"abstractor": "random"}, {"channel": "zero"}),
    ],
)
def test_the_results_are_the_same_whatever_the_batch_size(policy, options):
    models = small_policies(**policy)

    def play(batch):
        return evaluate_batch(
            models,
            ENV,
            16,
            seed=40,
            generator=torch.Generator().manual_seed(3),
            mask_generator=torch.Generator().manual_seed(4),
            batch=batch,
            **options,
        )

    one = play(1)
    assert play(7) == one
    assert play(64) == one  # more copies than episodes: all of them at once
    assert len(set(one["collisions"].values)) > 3  # episodes that differ


def test_an_episode_plays_the_same_in_a_longer_evaluation_and_follows_the_generator():
    models = small_policies(abstractor="mlp")

    def play(episodes, batch, seed=3):
        generator = torch.Generator().manual_seed(seed)
        return evaluate_batch(models, ENV, episodes, 40, generator=generator, batch=batch)

    shorter = play(12, 4)["episode_length"].values
    assert play(20, 6)["episode_length"].values[:12] == shorter
    assert play(12, 4, seed=5)["episode_length"].values != shorter


def test_every_episode_is_played_once_to_its_end_in_seed_order():
    models = small_policies(abstractor="none")
    steps = []
    results = evaluate_batch(models, ENV, 13, seed=7, batch=4, recorder=steps.append)
    played: dict[int, list[int]] = {}
    for record in steps:
        for episode, step in zip(record.episodes, record.steps, strict=True):
            played.setdefault(int(episode), []).append(int(step))
    assert sorted(played) == list(range(7, 20))
    lengths = [len(played[s]) for s in range(7, 20)]
    assert all(played[s] == list(range(n)) for s, n in zip(range(7, 20), lengths, strict=True))
    assert results["episode_length"].values == tuple(float(n) for n in lengths)
    assert results["episode_length"].n == 13
    # the batch stays full while an episode is left to start
    started: set[int] = set()
    for record in steps:
        started.update(record.episodes.tolist())
        assert len(record.live) == 4 or len(started) == 13


def test_a_worse_policy_gives_worse_results():
    trained, good = load_trained(QUICKSTART)
    _, worse = load_trained(QUICKSTART)
    for p in worse:  # the same perception, its moves nearly uniform
        with torch.no_grad():
            p.move_head.policy.weight.mul_(0.02)
            p.move_head.policy.bias.mul_(0.02)

    def play(models):
        return evaluate_batch(
            models, trained.env, 150, seed=10_000, generator=torch.Generator().manual_seed(0)
        )

    a, b = play(good), play(worse)
    assert a["team_success"].n == b["team_success"].n == 150
    for metric in ("team_success", "spl"):
        assert a[metric].mean - a[metric].ci95 > b[metric].mean + b[metric].ci95, metric
    assert a["episode_length"].mean < b["episode_length"].mean
    assert a["team_success"].mean > 0.85


def test_row_noise_draws_each_row_from_its_own_stream():
    streams = lambda: [np.random.default_rng([1, s]) for s in (5, 6, 7)]  # noqa: E731
    alone = [RowNoise([g]).draw((1, 4)) for g in streams()]
    together = RowNoise(streams()).draw((3, 4))
    assert np.array_equal(together, np.concatenate(alone))
    # a batch of two blocks (a shared policy's team): each stream's rows in turn
    twice = RowNoise(streams()).draw((6, 2))
    assert np.array_equal(twice[[0, 3]].ravel(), np.concatenate(alone)[0])
    with pytest.raises(ValueError, match="multiple of 3"):
        RowNoise(streams()).draw((4, 2))
    # in a transposed layout the values stay with their rows
    like = torch.zeros(4, 3).t()
    assert torch.equal(
        uniform_like(like, RowNoise(streams())), uniform((3, 4), RowNoise(streams()))
    )
    # torch generators draw what torch draws
    g = lambda: torch.Generator().manual_seed(2)  # noqa: E731
    assert torch.equal(uniform((3, 4), g()), torch.rand(3, 4, generator=g()))
    assert torch.equal(uniform_like(like, g()), torch.empty_like(like).uniform_(generator=g()))
    probs = torch.tensor([[0.0, 0.5, 0.5, 0.0]]).repeat(3, 1)
    assert torch.equal(categorical(probs, g()), torch.multinomial(probs, 1, generator=g())[:, 0])
    rows = RowNoise(streams())
    drawn = torch.cat([categorical(probs, rows) for _ in range(50)])
    assert set(drawn.tolist()) == {1, 2}  # both, and never one of probability 0


def test_the_full_batch_takes_fewer_decision_steps_than_chunks():
    trained, models = load_trained(QUICKSTART)
    full, chunked = [], []
    evaluate_batch(models, trained.env, 64, seed=7, batch=16, recorder=full.append)
    evaluate_chunked(models, trained.env, 64, seed=7, chunk=16, recorder=chunked.append)
    assert len(full) < 0.8 * len(chunked)
