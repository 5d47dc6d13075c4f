"""Evaluations with another mask than the MLP abstractor's own: seeded, recorded in the
eval JSON, and refused with one line where they cannot apply."""

from __future__ import annotations

import json

import pytest
import torch

from learners.evaluation.batch import evaluate_batch
from learners.networks.policy import make_policies
from learners.networks.random_masks import KeepRates
from learners.training.config import TrainSpec
from learners.training.supervisor import build, save
from mjnav.cli import main
from mjnav.experiments.scenario import load_scenario
from mjnav.world.config import ConfigError, NavConfig
from tests.conftest import TINY_HEADER, tiny_toml

ENV = NavConfig(size=7, density=0.15, max_steps=20, comm_bits=2)
POLICY = {"encoder_layers": 1, "hidden": 8, "core_size": 16, "head_hidden": 16}


def policies(abstractor: str = "mlp"):
    torch.manual_seed(0)
    return make_policies(TrainSpec.build(ENV, {**POLICY, "abstractor": abstractor}).policy)


def play(models, mask: str, mask_seed: int = 0):
    rates = KeepRates()
    results = evaluate_batch(
        models,
        ENV,
        6,
        seed=50,
        generator=torch.Generator().manual_seed(1),
        mask=mask,
        mask_generator=torch.Generator().manual_seed(mask_seed),
        keep_rates=rates,
    )
    return results["reward"].values, rates.summary()


def test_a_random_mask_evaluation_is_seeded_and_measures_its_keep_rates():
    models = policies()
    sampled, kept = play(models, "sampled")
    first, random = play(models, "random", mask_seed=3)
    again, random_again = play(models, "random", mask_seed=3)
    assert first == again and random == random_again
    assert random["views"] > 0 and 0.0 < random["edges_kept"] < 1.0
    assert len(random["edges_kept_by_relation"]) == 14
    every, full = play(models, "all")
    assert full["edges_kept"] == 1.0 and full["nodes_kept"] == 1.0
    # the evaluation leaves the policies with their own mask
    assert play(models, "sampled") == (sampled, kept)


SCENARIO = """
[[variant]]
name = "mlp"
policy = { abstractor = "mlp" }

[[variant]]
name = "none"
policy = { abstractor = "none" }

[[eval]]
name = "grid_random"
episodes = 2
mask = "random"
"""


def test_a_masked_evaluation_runs_on_the_mlp_variants_and_records_its_mask(tmp_path):
    path = tmp_path / "masks.toml"
    path.write_text(tiny_toml(header=TINY_HEADER, rest=SCENARIO))
    out = tmp_path / "run"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    data = json.loads((out / "mlp" / "seed_3" / "eval" / "grid_random.json").read_text())
    assert data["mask"] == "random" and 0.0 < data["kept"]["edges_kept"] < 1.0
    assert not (out / "none" / "seed_3" / "eval" / "grid_random.json").exists()


@pytest.mark.parametrize(
    ("rest", "match"),
    [
        (SCENARIO.replace('mask = "random"', 'mask = "half"'), "mask='half' is invalid: expected"),
        (
            SCENARIO.replace('abstractor = "mlp"', 'abstractor = "rgae"'),
            "mask='random' needs a variant with an MLP abstractor",
        ),
        (
            SCENARIO.replace('mask = "random"', 'mask = "all"\nbatched = false'),
            "mask='all' needs backend='grid' with batched=true",
        ),
    ],
)
def test_bad_masked_evaluations_name_the_value(tmp_path, rest, match):
    path = tmp_path / "bad.toml"
    path.write_text(tiny_toml(header=TINY_HEADER, rest=rest))
    with pytest.raises(ConfigError, match=match):
        load_scenario(path)


def test_mjnav_eval_refuses_a_mask_without_an_mlp_abstractor_in_one_line(tmp_path, capsys):
    spec = TrainSpec.build(ENV, {**POLICY, "abstractor": "none"}, {"workers": 1})
    save(build(spec, tmp_path))
    code = main(["eval", "--run", str(tmp_path), "--mask", "random", "--episodes", "1"])
    err = capsys.readouterr().err.strip()
    assert code != 0 and len(err.splitlines()) == 1
    assert "--mask random needs a policy with an MLP abstractor" in err
    assert "abstractor='none'" in err
