"""paper_fig4_star_8m: the star trained at Fig. 4's 8M recipe beside Fig. 4's own policies."""

from __future__ import annotations

import dataclasses
import json

import pytest

from mjnav.experiments.runner import Budget, check_runs, require_trained, variant_spec
from mjnav.experiments.scenario import load_scenario
from mjnav.world.errors import UserError


def test_the_star_scenario_trains_the_star_and_reuses_fig4s_policies():
    star = load_scenario("paper_fig4_star_8m")
    fig4 = load_scenario("paper_fig4_relations_8m")
    assert [v.name for v in star.variants] == ["local8", "remote4", "all14", "remote4_star"]
    assert {v.name: v.policies for v in star.variants} == {
        "local8": "paper_fig4_relations_8m/local8",
        "remote4": "paper_fig4_relations_8m/remote4",
        "all14": "paper_fig2_abstraction_8m/mlp",
        "remote4_star": "",
    }
    trained = star.variant_config(star.variant("remote4_star"))
    assert trained["policy"]["relations"] == "remote4_star"
    assert trained["policy"]["abstractor"] == "none"
    assert trained["train"] == fig4.variant_config(fig4.variant("remote4"))["train"]  # 8M recipe
    assert trained["env"] == fig4.env
    ours = {c.name: c for c in star.claims if "star" in c.name}
    assert set(ours) == {
        "star_beats_local8",
        "star_beats_local8_curve",
        "star_beats_remote4",
        "star_beats_remote4_curve",
    }
    assert not any(c.paper for c in ours.values())
    assert {c.family for c in ours.values()} == {"secondary"}  # planned, apart from Fig. 4's
    assert {c.eval for c in ours.values()} == {"density_0.15", ""}


def test_fig4s_trained_runs_pass_the_star_scenarios_recipe_check(tmp_path):
    star = load_scenario("paper_fig4_star_8m")
    fig4 = load_scenario("paper_fig4_relations_8m")
    sources = {
        "local8": "paper_fig4_relations_8m/local8",
        "remote4": "paper_fig4_relations_8m/remote4",
    }
    for name, source in sources.items():
        run = tmp_path / source / "seed_0"
        run.mkdir(parents=True)
        spec = variant_spec(fig4, fig4.variant(name), 0, Budget())
        (run / "config.json").write_text(json.dumps(spec.to_dict()))
        (run / "train_done.json").write_text("{}")
    out = tmp_path / "paper_fig4_star_8m"
    star = dataclasses.replace(star, variants=star.variants[:2] + star.variants[3:])  # no all14
    check_runs(star, out, Budget(), [0])
    for variant in star.variants[:2]:
        require_trained(star, variant, 0, out)
    # a run trained on another recipe is refused
    config = json.loads((tmp_path / sources["remote4"] / "seed_0" / "config.json").read_text())
    config["policy"]["relations"] = "remote4_star"
    (tmp_path / sources["remote4"] / "seed_0" / "config.json").write_text(json.dumps(config))
    with pytest.raises(UserError, match="policy.relations: run 'remote4_star', asked 'remote4'"):
        check_runs(star, out, Budget(), [0])
