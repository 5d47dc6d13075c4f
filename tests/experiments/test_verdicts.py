"""The paper's claims decided in the report, the seeds table, channel evaluations,
the probes phase and scenarios that evaluate another scenario's policies."""

import json

import numpy as np
import pytest

from learners.evaluation.stats import holm, minimum_detectable_effect, seed_t_test
from mjnav.cli import main
from mjnav.experiments.reports.verdicts import (
    Comparison,
    claim_verdict,
    claims_section,
    completeness,
    decide,
    decide_all,
    paired,
)
from mjnav.experiments.scenario import load_scenario
from mjnav.world.config import ConfigError
from tests.conftest import tiny_toml


def compared(values, op=">", p_adjusted=float("nan"), family_size=1):
    return Comparison("a", op, "b", seed_t_test(values), p_adjusted, family_size)


def test_a_verdict_word_for_each_branch():
    up = compared([0.20, 0.21, 0.19, 0.20, 0.22])
    assert up.status == "supported" and up.test.p < 0.001
    assert compared([0.20, 0.21, 0.19, 0.20, 0.22], "<").status == "contradicted"
    # Significant alone, not after Holm's adjustment in a family of 40.
    weak = compared([0.05, 0.02, 0.03, 0.06, 0.01])
    assert weak.test.p < 0.05
    assert weak.status == "supported"
    assert compared(weak.test.values, p_adjusted=min(1.0, 40 * weak.test.p)).status != "supported"
    # Three seeds whose difference is real but spread: more seeds would decide it.
    spread = compared([0.022, 0.001, 0.022])
    assert spread.test.p > 0.05 and spread.needed == 8  # d = 1.24
    assert spread.status == "not decidable below 8 seeds"
    # At a stricter family level the same values need more seeds.
    assert compared([0.022, 0.001, 0.022], family_size=6).needed > 8
    # A difference near 0 beside its spread: no seed count up to 50 decides it.
    flat = compared([0.01, -0.012, 0.004])
    assert flat.needed is None and flat.status == "not decided"
    assert compared([0.3]).status == "not decidable below 2 seeds"
    assert Comparison("a", ">", "b", None).status == "no data"
    against = compared([0.20, 0.21, 0.19, 0.20, 0.22], "<")
    assert claim_verdict([up, up]) == "supported"
    assert claim_verdict([up, against]) == "mixed"
    assert claim_verdict([against, flat]) == "contradicted"
    assert claim_verdict([up, spread]) == "not decidable below 8 seeds"
    # A comparison no seed count decides leaves the claim, which needs it, not decided.
    assert claim_verdict([up, spread, flat]) == "not decided"
    assert claim_verdict([up, flat]) == "not decided"
    assert claim_verdict([up, Comparison("a", ">", "b", None)]) == "not decided"
    # Spread seeds leaning the other way: more seeds are expected to contradict.
    leaning = compared([0.022, 0.001, 0.022], "<")
    assert leaning.status == "not decidable below 8 seeds (observed against the claim)"
    assert claim_verdict([spread, leaning]) == (
        "not decidable below 8 seeds (observed against the claim)"
    )
    # The seeds needed, at the ends of the spread's 80% interval.
    low, high = spread.needed_range
    assert low is not None and low < 8 and (high is None or high > 8)
    # Seeds that do not vary: no test, not decided.
    assert compared([0.1, 0.1, 0.1]).status == "not decided"
    # The MDE is what its seeds detect with 80% power at the family's level.
    assert spread.detectable == pytest.approx(
        minimum_detectable_effect(spread.test.sd, 3, 0.05), rel=1e-9
    )


def evaluation(means, episodes=300, seed=0, sd=0.3):
    """variant → seed → eval JSON with per-episode reward values around each mean."""
    rng = np.random.default_rng(seed)
    return {
        v: {
            s: {"metrics": {"reward": {"values": list(rng.normal(m, sd, episodes))}}}
            for s, m in enumerate(ms)
        }
        for v, ms in means.items()
    }


def test_claims_on_an_evaluation_and_on_curves():
    evals = {
        "d": evaluation(
            {"mlp": [1.5, 1.6, 1.55], "none": [1.0, 1.1, 1.05], "rgae": [1.5, 1.0, 1.6]}
        )
    }
    evals["d"]["baseline-random"] = {0: evaluation({"r": [0.5]})["r"][0]}
    curves = {
        v: {
            s: [{"step": 1.0, "reward": m}, {"step": 2.0, "reward": m + 0.1}]
            for s, m in enumerate(ms)
        }
        for v, ms in {"mlp": [1.0, 1.1, 1.2], "none": [1.5, 1.62, 1.68]}.items()
    }
    claims = [
        {"name": "abstraction", "eval": "d", "metric": "reward",
         "compare": ["mlp > none", "mlp > baseline-random"]},
        {"name": "rgae", "eval": "d", "metric": "reward", "compare": ["rgae > none"]},
        {"name": "curve", "eval": "", "metric": "reward", "compare": ["mlp > none"]},
    ]  # fmt: skip
    got = [claim_verdict(decide(c, curves, evals)) for c in claims]
    assert got[0] == "supported" and got[2] == "contradicted"
    # rgae: +0.5, −0.1, +0.55 over 3 seeds; more seeds would decide it
    assert got[1].startswith("not decidable below")
    # A run still training is compared over the steps both have: none's later, higher
    # evaluations do not count against mlp's shorter curve.
    curves["none"][0].append({"step": 3.0, "reward": 9.0})
    assert decide(claims[2], curves, evals)[0].test.estimate == pytest.approx(-0.5)
    baseline = decide(claims[0], curves, evals)[1]
    assert baseline.seeds == 3 and min(baseline.test.values) > 0.9  # beside every seed
    # The three claims are one family: Holm's adjustment counts every comparison in it.
    adjusted = [c for _, cs in decide_all(claims, curves, evals) for c in cs]
    assert [c.family_size for c in adjusted] == [4, 4, 4, 4]
    raw = [c.test.p for c in adjusted]
    assert [c.p_adjusted for c in adjusted] == pytest.approx(list(holm(raw)))
    text = "\n".join(
        claims_section({"claims": claims, "seeds_planned": [0, 1, 2, 3]}, curves, evals, complete=3)
    )
    assert "**Provisional:** 3 of 4 planned seeds" in text
    assert "| **abstraction** | reward, eval `d` | mlp > none | 3 |" in text
    assert "**contradicted**" in text and "training curve" in text
    assert claims_section({}, curves, evals, 0) == []


def test_seeds_are_paired_by_number_and_each_interval_stands_alone():
    # seed 1 of b is missing: seed 2 must meet seed 2, and a's seed 1 is left out.
    assert paired("a", {0: "a0", 1: "a1", 2: "a2"}, "b", {0: "b0", 2: "b2"}) == (
        ["a0", "a2"],
        ["b0", "b2"],
    )
    assert paired("baseline-x", {0: "r"}, "b", {1: "b1", 4: "b4"}) == (["r", "r"], ["b1", "b4"])
    # mlp seeds 0 and 2 beat none's seeds 0 and 2 by 0.5; mlp's seed 1 is far below, but
    # none has no seed 1, so it must not be set beside none's seed 2.
    evals = {"d": evaluation({"mlp": [1.5, -5.0, 1.6], "none": [1.0, 9.0, 1.1]})}
    del evals["d"]["none"][1]
    only = decide({"name": "c", "eval": "d", "compare": ["mlp > none"]}, {}, evals)[0]
    assert only.seeds == 2 and min(only.test.values) > 0.4
    assert only.test.estimate == pytest.approx(0.5, abs=0.05)
    # A comparison's interval does not depend on the comparisons decided before it.
    evals = {
        "d": evaluation(
            {"mlp": [1.5, 1.6, 1.55], "none": [1.0, 1.1, 1.05], "rgae": [1.5, 1.0, 1.6]}
        )
    }
    both = decide({"name": "c", "eval": "d", "compare": ["mlp > none", "rgae > none"]}, {}, evals)
    alone = decide({"name": "c", "eval": "d", "compare": ["rgae > none"]}, {}, evals)
    assert both[1].test == alone[0].test


def test_comparisons_the_paper_does_not_make_are_reported_apart():
    evals = {"d": evaluation({"mlp": [1.5, 1.6, 1.55], "none": [1.0, 1.1, 1.05]})}
    claims = [
        {"name": "paper_claim", "eval": "d", "metric": "reward", "compare": ["mlp > none"],
         "text": "MLP above none."},
        {"name": "reversed", "eval": "d", "metric": "reward", "compare": ["none > mlp"],
         "text": "The same the other way.", "paper": False},
    ]  # fmt: skip
    text = "\n".join(
        claims_section({"claims": claims, "seeds_planned": [0, 1, 2]}, {}, evals, complete=3)
    )
    paper, further = text.split("### Exploratory comparisons (not claims of the paper)")
    assert "**paper_claim**" in paper and "**supported**" in paper and "reversed" not in paper
    assert "- **paper_claim**: MLP above none." in paper
    assert "**reversed**" in further and "**contradicted**" in further
    assert "paper_claim" not in further and "- **reversed**: The same the other way." in further
    only = claims_section({"claims": claims[1:], "seeds_planned": [0, 1, 2]}, {}, evals, 3)
    assert "in the paper's words" not in "\n".join(only) and "**reversed**" in "\n".join(only)


def test_the_seeds_table_says_what_is_complete(tmp_path):
    meta = {
        "variants": ["a", "b"],
        "seeds_planned": [0, 1],
        "evals": ["d"],
        "total_steps": {"a": 1000, "b": 1000},
    }
    for v, s in (("a", 0), ("a", 1), ("b", 0)):
        d = tmp_path / v / f"seed_{s}"
        (d / "eval").mkdir(parents=True)
        (d / "checkpoint.pt").write_bytes(b"")
        (d / "metrics.csv").write_text("step,reward\n250,1.0\n500,1.2\n")
    for v, s in (("a", 0), ("a", 1), ("b", 0)):
        if (v, s) != ("a", 1):
            (tmp_path / v / f"seed_{s}" / "train_done.json").write_text("{}")
    (tmp_path / "a" / "seed_0" / "eval" / "d.json").write_text("{}")
    lines, complete = completeness(tmp_path, meta)
    table = "\n".join(lines)
    assert "| a | complete | training (step 500 of 1,000) |" in table
    assert "| b | trained, 0 of 1 evaluations | not started |" in table
    assert complete == 0  # b's seed 0 lacks its evaluation
    (tmp_path / "b" / "seed_0" / "eval" / "d.json").write_text("{}")
    assert completeness(tmp_path, meta)[1] == 1


#: The setting both scenarios train and evaluate in: the tiny test scenario's, with walls,
#: a shorter episode and a policy without a core.
SETTING = {
    "env": {"density": 0.1, "max_steps": 20},
    "policy": {
        "abstractor": "mlp",
        "core": "none",
        "share_parameters": True,
        "core_size": None,
        "head_hidden": None,
    },
}

TWO = tiny_toml(
    """
# two: a test scenario with channel evaluations, probes and claims
[scenario]
name = "two"
seeds = [0, 1]
""",
    rest="""
[[variant]]
name = "mlp"

[[variant]]
name = "none"
policy = { abstractor = "none" }

[[eval]]
name = "d"
episodes = 6
baselines = ["random"]

[[eval]]
name = "d_zero"
episodes = 6
channel = "zero"

[[eval]]
name = "d_shuffle"
episodes = 6
channel = "shuffle"

[analysis]
episodes = 3

[[claim]]
name = "abstraction_helps"
text = "MLP above none."
compare = ["mlp > none", "mlp > baseline-random"]
eval = "d"

[[claim]]
name = "curve"
compare = ["mlp > none"]
metric = "timeout"
role = "secondary"

[report]
curves = ["reward"]
""",
    train={"total_steps": 40, "eval_every": 20},
    **SETTING,
)

LATER = tiny_toml(
    """
# later: evaluates two's policies elsewhere
[scenario]
name = "later"
seeds = [0, 1]
train_from = "two"
""",
    rest="""
[[variant]]
name = "mlp"

[[eval]]
name = "dense"
episodes = 5
env = { density = 0.3 }

[report]
curves = []
""",
    train=None,
    **SETTING,
)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (('channel = "zero"', 'channel = "loud"'), "channel='loud' is invalid"),
        (('"mlp > none", "mlp', '"mlp >> none", "mlp'), "compare entry 'mlp >> none'"),
        (('"mlp > none", "mlp', '"mlp > nobody", "mlp'), "names 'nobody'"),
        (('eval = "d"', 'eval = "e"'), "eval 'e' is not one of"),
        (('metric = "timeout"', 'metric = "joy"'), "metric='joy' is invalid"),
        (("episodes = 3", "episodes = -1"), "episodes=-1 is invalid"),
        (("[analysis]", '[analysis]\nvariants = ["x"]'), r"variants \['x'\]"),
        (('role = "secondary"', 'role = "main"'), "role='main' is invalid"),
        (('role = "secondary"', 'role = "primary"'), "a question has one primary test"),
    ],
)
def test_bad_claims_channels_and_analyses_are_named(tmp_path, edit, match):
    path = tmp_path / "two.toml"
    path.write_text(TWO.replace(*edit))
    with pytest.raises(ConfigError, match=match):
        load_scenario(path)


def test_channel_evaluations_probes_claims_and_a_scenario_on_its_policies(tmp_path, capsys):
    (tmp_path / "two.toml").write_text(TWO)
    (tmp_path / "later.toml").write_text(LATER)
    runs = tmp_path / "runs"
    # Fig. 3's pattern: evaluating policies that are not trained yet is one clear line.
    assert main(["run", str(tmp_path / "later.toml"), "--out", str(runs / "later")]) == 2
    err = capsys.readouterr().err
    assert "run `mjnav run two` first" in err and len(err.strip().splitlines()) == 1
    assert main(["run", str(tmp_path / "two.toml"), "--out", str(runs / "two"), "--quiet"]) == 0
    log = capsys.readouterr().out
    assert (
        log.index("mlp seed 0: starting")
        < log.index("none seed 0: starting")
        < log.index("mlp seed 1: starting")
    )  # seed by seed
    zero = json.loads((runs / "two" / "mlp" / "seed_1" / "eval" / "d_zero.json").read_text())
    assert zero["channel"] == "zero" and len(zero["metrics"]["reward"]["values"]) == 6
    probes = json.loads((runs / "two" / "mlp" / "seed_0" / "analysis" / "probes.json").read_text())
    assert probes["channel"]["samples_sent"] > 0 and probes["abstraction"]["observations"] > 0
    none = json.loads((runs / "two" / "none" / "seed_0" / "analysis" / "probes.json").read_text())
    assert none["abstraction"] is None and none["channel"] is not None
    report = (runs / "two" / "report.md").read_text()
    for section in (
        "## Seeds",
        "## Claims",
        "## Is the channel used?",
        "## What does abstraction keep?",
    ):
        assert section in report
    assert "| mlp | complete | complete |" in report and "Provisional" not in report
    assert "| **abstraction_helps** | reward, eval `d` | mlp > none | 2 |" in report
    assert "zero (`d_zero` vs `d`)" in report and "I(received; next move)" in report
    assert "I(symbol; goal cell), on the goal" in report
    assert "samples_waiting_sent" in probes["channel"]
    assert probes["channel"]["mi_symbol_goal_in_view"]["block_null_mean"] is not None
    assert "by episode" in report
    assert (runs / "two" / "plots" / "abstraction_mlp.png").stat().st_size > 1000
    # The later scenario trains nothing and writes its evaluations in its own directory.
    assert main(["run", str(tmp_path / "later.toml"), "--out", str(runs / "later"), "--quiet"]) == 0
    assert "[train]" not in capsys.readouterr().out
    dense = json.loads((runs / "later" / "mlp" / "seed_1" / "eval" / "dense.json").read_text())
    assert (
        dense["env"]["density"] == 0.3
        and not (runs / "later" / "mlp" / "seed_1" / "checkpoint.pt").exists()
    )
    later = (runs / "later" / "report.md").read_text()
    assert "policies trained in `two`" in later and "| mlp | complete | complete |" in later
    # Fig. 4's pattern: one variant reuses another run's policies, curve included.
    reuse = (
        LATER.replace('train_from = "two"\n', "")
        .replace('name = "mlp"\n', 'name = "all"\npolicies = "two/mlp"\n')
        .replace("curves = []", 'curves = ["reward"]')
    )
    (tmp_path / "reuse.toml").write_text(reuse)
    assert main(["run", str(tmp_path / "reuse.toml"), "--out", str(runs / "reuse"), "--quiet"]) == 0
    assert "[train]" not in capsys.readouterr().out
    copied = runs / "reuse" / "all" / "seed_0" / "metrics.csv"
    assert copied.read_text() == (runs / "two" / "mlp" / "seed_0" / "metrics.csv").read_text()
    text = (runs / "reuse" / "report.md").read_text()
    assert "`all` is `two/mlp`" in text and "| all | complete | complete |" in text
    assert (runs / "reuse" / "plots" / "curve_reward.png").exists()


def test_curves_leave_out_a_seed_still_training_beside_finished_ones(tmp_path):
    from mjnav.experiments.reports.curves import read_curves

    for variant, seed, rows, done in (("a", 0, 3, True), ("a", 1, 1, False), ("b", 0, 2, False)):
        d = tmp_path / variant / f"seed_{seed}"
        d.mkdir(parents=True)
        lines = ["step,reward"] + [f"{100 * (k + 1)},1.0" for k in range(rows)]
        (d / "metrics.csv").write_text("\n".join(lines) + "\n")
        if done:
            (d / "train_done.json").write_text("{}")
    curves = read_curves(tmp_path)
    assert sorted(curves["a"]) == [0] and len(curves["a"][0]) == 3
    assert sorted(curves["b"]) == [0]  # no finished seed: the run in progress is shown


def test_a_fractions_curve_band_stays_in_zero_one_and_reward_is_not_clipped():
    from mjnav.experiments.reports.curves import curve_band

    mean, ci = np.array([0.05, 0.5, 0.97]), np.array([0.2, 0.1, 0.2])
    low, high = curve_band("team_success", mean, ci)
    np.testing.assert_allclose(low, [0.0, 0.4, 0.77])
    np.testing.assert_allclose(high, [0.25, 0.6, 1.0])
    low, high = curve_band("reward", mean, ci)
    np.testing.assert_allclose(low, mean - ci)
    np.testing.assert_allclose(high, mean + ci)


def test_an_intervened_evaluation_meets_its_intact_one_across_a_new_env_key():
    from mjnav.experiments.reports.probes import channel_section

    def run(channel, env, mean):
        rng = np.random.default_rng(0)
        meta = {"backend": "grid", "seed": 10, "greedy": False, "channel": channel, "env": env}
        return {
            "mlp": {
                s: {
                    **meta,
                    "metrics": {
                        m: {"values": list(rng.normal(mean, 0.1, 50))}
                        for m in ("team_success", "reward", "spl")
                    },
                }
                for s in range(2)
            }
        }

    old = {"size": [7, 7], "density": 0.15}  # written before goal_cells existed
    evals = {
        "d": run("intact", old, 1.0),
        "d_shuffle": run("shuffle", {**old, "goal_cells": None}, 0.5),
        "far": run("zero", {**old, "density": 0.3}, 0.5),
    }
    text = "\n".join(channel_section(evals, {}))
    assert "| mlp | shuffle (`d_shuffle` vs `d`) | 2 |" in text and "drop +0.5" in text
    assert "`far`" not in text  # another density has no intact reference


def test_only_the_team_success_drops_of_variants_with_a_channel_are_tested():
    from mjnav.experiments.reports.probes import channel_section

    def run(channel, drop, seed=0):
        rng = np.random.default_rng(seed)
        meta = {"backend": "grid", "seed": 10, "greedy": False, "channel": channel}
        return {
            v: {
                s: {
                    **meta,
                    "env": {"size": [7, 7], "comm_bits": bits, "n_agents": 2},
                    "metrics": {
                        m: {"values": list(rng.normal(1.0 - drop * (bits > 0) * (s + 3), 0.1, 60))}
                        for m in ("team_success", "reward", "spl")
                    },
                }
                for s in range(3)
            }
            for v, bits in (("bits_0", 0), ("bits_6", 6))
        }

    text = "\n".join(channel_section({"d": run("intact", 0.0), "d_zero": run("zero", 0.1, 1)}, {}))
    rows = {line.split(" | ")[0]: line for line in text.splitlines() if "`d_zero`" in line}
    tested = rows["| bits_6"].split(" | ")
    # team success tested and decided (drops of about 0.3, 0.4, 0.5); reward and SPL not
    assert ", p " in tested[3] and ", p " not in tested[4] and ", p " not in tested[5]
    assert ", p " not in rows["| bits_0"]  # no channel: the noise, untested


def test_the_mutual_information_table_shows_the_episode_null_where_every_seed_has_it():
    from mjnav.experiments.reports.probes import channel_section

    def probe(block):
        mi = {"bits": 0.2, "null_mean": 0.01, "null_max": 0.02}
        if block:
            mi |= {"block_null_mean": 0.15, "block_null_max": 0.3}
        keys = ("mi_symbol_goal_in_view", "mi_symbol_goal_direction", "mi_received_next_move")
        return {"channel": {"symbols_used": 4, "symbol_entropy": 2.0} | dict.fromkeys(keys, mi)}

    both = "\n".join(channel_section({}, {"mlp": {0: probe(True), 1: probe(True)}}))
    assert "| mlp | 2 | 4 | 2.00 | 0.2000 (null 0.0100, by episode 0.1500) |" in both
    # A seed probed before the episode null existed: the table shows the sample null only.
    mixed = "\n".join(channel_section({}, {"mlp": {0: probe(True), 1: probe(False)}}))
    assert "| 0.2000 (null 0.0100) |" in mixed and "by episode 0." not in mixed


def test_each_role_is_a_family_of_its_own(tmp_path):
    evals = {"d": evaluation({"mlp": [1.5, 1.6, 1.55], "none": [1.0, 1.1, 1.05]})}
    reward = {"name": "reward", "eval": "d", "metric": "reward", "compare": ["mlp > none"]}
    claims = [
        reward,
        {**reward, "name": "timeout", "compare": ["none < mlp"], "role": "secondary"},
        {**reward, "name": "spl", "compare": ["mlp > none", "none < mlp"], "paper": False},
    ]
    sizes = {c["name"]: [x.family_size for x in cs] for c, cs in decide_all(claims, {}, evals)}
    assert sizes == {"reward": [1], "timeout": [1], "spl": [2, 2]}
    text = "\n".join(claims_section({"claims": claims, "seeds": [0, 1, 2]}, {}, evals, 3))
    primary, rest = text.split("### Secondary comparisons")
    secondary, exploratory = rest.split("### Exploratory comparisons")
    assert "**reward**" in primary and "**timeout**" in secondary and "**spl**" in exploratory
    # A secondary claim may repeat a primary comparison in another metric.
    path = tmp_path / "two.toml"
    path.write_text(TWO.replace('name = "curve"\n', 'name = "curve"\neval = "d"\n'))
    assert [c.family for c in load_scenario(path).claims] == ["primary", "secondary"]
