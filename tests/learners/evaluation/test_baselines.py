"""Baselines, the evaluation metrics and ``mjnav eval --policy``."""

import json

import numpy as np
import pytest

import mjnav
from learners.evaluation.baselines import first_move, make_baseline
from learners.evaluation.evaluate import evaluate
from learners.evaluation.metrics import estimate, spl
from mjnav.cli import main


def test_spl_formula():
    assert spl(False, 5, 5) == 0.0
    assert spl(True, 5, 5) == 1.0
    assert spl(True, 5, 10) == 0.5
    assert spl(True, 0, 0) == 1.0


def test_estimate_is_a_95_percent_interval():
    e = estimate([0.0, 1.0] * 50)
    assert e.mean == 0.5 and e.n == 100
    assert e.ci95 == pytest.approx(1.96 * np.std([0.0, 1.0] * 50, ddof=1) / 10)


def test_first_move_finds_a_shortest_path():
    passable = np.ones((3, 5), bool)
    passable[1, 1:4] = False
    move = first_move(passable, (1, 0), lambda c: c == (1, 4), np.random.default_rng(0))
    assert move in (0, 1)  # around the wall, north or south
    assert first_move(passable, (1, 0), lambda c: False, np.random.default_rng(0)) is None


def metrics(policy, episodes=30, **config):
    env = mjnav.parallel_env(**config)
    pol = make_baseline(policy, env.possible_agents, env.config.comm_bits, np.random.default_rng(0))
    return evaluate(env, pol, episodes, seed=100)


def test_baselines_rank_as_expected():
    oracle, frontier, rand = (metrics(p, max_steps=300) for p in ("oracle", "frontier", "random"))
    assert oracle["team_success"].mean == 1.0 and oracle["spl"].mean > 0.9
    assert frontier["team_success"].mean >= 0.9
    assert frontier["spl"].mean > rand["spl"].mean
    assert rand["timeout"].mean > oracle["timeout"].mean
    assert oracle["reward"].mean == pytest.approx(2.0)  # goal + team reward per agent


def test_frontier_explores_blind():
    # With a 1×1 view a robot sees only its own cell: it must step into unseen cells
    # and learn walls by bumping into them (before, it paced between two known cells).
    config = dict(size=9, density=0.15, view=1, max_steps=200)
    frontier, rand = (metrics(p, episodes=20, **config) for p in ("frontier", "random"))
    assert frontier["team_success"].mean >= 0.9
    assert frontier["team_success"].mean > rand["team_success"].mean


def test_evaluation_is_seeded():
    a = metrics("random", episodes=10, max_steps=100)
    b = metrics("random", episodes=10, max_steps=100)
    assert a == b


def test_eval_command_prints_and_writes_json(tmp_path, capsys):
    out = tmp_path / "m.json"
    assert main(["eval", "--policy", "oracle", "--episodes", "5", "--json", str(out)]) == 0
    text = capsys.readouterr().out
    assert "team_success" in text and "spl" in text
    data = json.loads(out.read_text())
    assert data["policy"] == "oracle" and data["metrics"]["team_success"]["n"] == 5


def test_eval_command_user_errors_exit_2(capsys):
    assert main(["eval", "--policy", "random", "--episodes", "0"]) == 2
    assert "error: --episodes must be at least 1" in capsys.readouterr().err
    assert main(["eval", "--policy", "random", "--density", "1.5"]) == 2
    err = capsys.readouterr().err
    assert "density=1.5 is invalid" in err and "Traceback" not in err
