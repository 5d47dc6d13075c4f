"""Baselines, the evaluation metrics and ``mjnav eval --policy``."""

import hashlib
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


def play(policy, seeds, **config):
    """Per episode, each robot's (path length, shortest path, reached) under ``policy``."""
    env = mjnav.parallel_env(**config)
    pol = make_baseline(policy, env.possible_agents, env.config.comm_bits, np.random.default_rng(0))
    rows = []
    for seed in seeds:
        obs, infos = env.reset(seed=seed)
        pol.reset(env.layout, infos)
        while env.agents:
            obs, _, _, _, infos = env.step(pol.act(obs, infos))
        rows.append(
            [(i["path_length"], i["shortest_path"], i["reached_goal"]) for i in infos.values()]
        )
    return rows


def test_oracle_message_tells_every_robot_the_true_goal_cell():
    env = mjnav.parallel_env(size=11, density=0.15, n_agents=3, goal_seen_by=[0], goal_known_by=[0])
    oracle = make_baseline("oracle_message", env.possible_agents, 0, np.random.default_rng(0))
    frontier = make_baseline("frontier", env.possible_agents, 0, np.random.default_rng(0))
    for seed in range(5):
        obs, infos = env.reset(seed=seed)
        oracle.reset(env.layout, infos)
        goal = tuple(int(x) for x in env.layout.goal)
        assert [oracle.told_goal(obs[a]) for a in env.possible_agents] == [goal] * 3
        # frontier reads the env's goal entry: only robot 0 is told
        assert [frontier.told_goal(obs[a]) for a in env.possible_agents] == [goal, None, None]


def test_oracle_message_reaches_a_goal_no_robot_sees():
    config = dict(size=11, density=0.15, view=3, max_steps=60, goal_seen_by=[])
    told, blind = (metrics(p, episodes=20, **config) for p in ("oracle_message", "frontier"))
    assert told["team_success"].mean == 1.0
    assert blind["team_success"].mean < 0.8  # it finds the goal only by stepping on it


def test_frontier_heads_for_a_told_goal():
    # One robot in an open room: told the goal, it walks a shortest path (unseen cells
    # planned as free); told nothing, it explores until the goal comes into view.
    config = dict(size=9, density=0.0, n_agents=1, view=3, max_steps=100)
    seeds = range(20)
    told = play("frontier", seeds, goal_known_by=[0], **config)
    for [(taken, shortest, reached)] in told:
        assert reached and taken <= shortest + 1
    untold = play("frontier", seeds, **config)
    assert all(reached for [(_, _, reached)] in untold)
    assert np.mean([t for [(t, _, _)] in untold]) > np.mean([t for [(t, _, _)] in told]) + 1


def test_frontier_heads_for_a_told_goal_through_clutter():
    config = dict(size=11, density=0.15, n_agents=1, view=3, max_steps=200, goal_known_by=[0])
    told = play("frontier", range(20), **config)
    assert all(reached for [(_, _, reached)] in told)
    taken, shortest = (np.mean([row[0][k] for row in told]) for k in (0, 1))
    assert taken <= 1.5 * shortest  # replanning around walls seen late costs little


def frontier_moves(episodes=4, **config):
    """A digest of every move the frontier team takes in ``episodes`` seeded episodes."""
    env = mjnav.parallel_env(**config)
    pol = make_baseline(
        "frontier", env.possible_agents, env.config.comm_bits, np.random.default_rng(0)
    )
    moves = []
    for k in range(episodes):
        obs, infos = env.reset(seed=k)
        pol.reset(env.layout, infos)
        while env.agents:
            actions = pol.act(obs, infos)
            moves.extend(actions[a]["move"] for a in env.possible_agents)
            obs, _, _, _, infos = env.step(actions)
    return hashlib.sha256(bytes(moves)).hexdigest()[:16], len(moves)


@pytest.mark.parametrize(
    ("config", "digest"),
    [
        (dict(size=15, density=0.15, view=7, max_steps=200), ("261dcaf251a6544d", 218)),
        (dict(size=9, density=0.15, view=1, max_steps=100), ("a825bb15506cfde9", 318)),
        (
            dict(
                size=15,
                density=0.15,
                view=7,
                max_steps=200,
                goal_seen_by=[0],
                comm_bits=6,
                observe_position=True,
            ),
            ("ba3086ae9f9766c5", 934),
        ),
    ],
)
def test_frontier_told_nothing_moves_as_before(config, digest):
    # Recorded with the frontier planner before it read a told goal: a robot told
    # nothing must take the same moves, so the baseline figures in results/ stand.
    assert frontier_moves(**config) == digest
