"""Information asymmetry on the grid backend: who sees the goal, who is told its cell,
and a horizon set by the shortest paths; in the Dict and the flat observations."""

import math

import numpy as np
import pytest
from pettingzoo.test import parallel_api_test

import mjnav
from mjnav.envs.spaces import NO_GOAL
from mjnav.world.maze import Layout
from mjnav.world.tiles import Tile

ROOM = Layout.from_text(
    """
    #######
    #..G..#
    #0...1#
    #######
    """
)
SMALL = {"size": 9, "view": 5, "density": 0.1}


def visible(cell, centre, view):
    return all(abs(a - b) <= view // 2 for a, b in zip(cell, centre, strict=True))


def test_the_goal_is_hidden_from_exactly_the_robots_not_named():
    kw = {**SMALL, "n_agents": 3, "max_steps": 60}
    hidden_env = mjnav.parallel_env(goal_seen_by=(1,), **kw)
    twin = mjnav.parallel_env(**kw)  # same seeds: same mazes and moves, everyone sees
    rng = np.random.default_rng(0)
    in_view = {0: 0, 1: 0, 2: 0}
    for seed in range(8):
        obs, _ = hidden_env.reset(seed=seed)
        full, _ = twin.reset(seed=seed)
        while hidden_env.agents:
            goal, cells = hidden_env.layout.goal, hidden_env.positions
            for i, agent in enumerate(hidden_env.possible_agents):
                tiles, truth = obs[agent]["tiles"], full[agent]["tiles"]
                if i == 1:
                    assert np.array_equal(tiles, truth)
                else:
                    assert not (tiles == Tile.GOAL).any()
                    waiting = any(c == goal for j, c in enumerate(cells) if j != i)
                    expected = np.where(
                        truth == Tile.GOAL, Tile.AGENT if waiting else Tile.FLOOR, truth
                    )
                    assert np.array_equal(tiles, expected)
                if visible(goal, cells[i], 5) and cells[i] != goal:
                    in_view[i] += 1
            actions = {a: int(rng.integers(4)) for a in hidden_env.agents}
            obs, *_ = hidden_env.step(actions)
            full, *_ = twin.step(actions)
    assert min(in_view.values()) > 0, in_view  # every robot had the goal in its view


def test_a_robot_waiting_on_a_hidden_goal_shows_as_a_robot():
    env = mjnav.parallel_env(layout=ROOM.to_text(), view=5, goal_seen_by=(0,))
    obs, _ = env.reset(seed=0)
    assert obs["robot_0"]["tiles"][1, 4] == Tile.GOAL  # (1, 3) from (2, 1)
    assert obs["robot_1"]["tiles"][1, 0] == Tile.FLOOR  # (1, 3) from (2, 5)
    for move in (3, 3, 0):  # robot_0 walks onto the goal, robot_1 bumps the wall below
        obs, *_ = env.step({"robot_0": move, "robot_1": 1})
    assert env.arrived == [True, False]
    assert obs["robot_1"]["tiles"][1, 0] == Tile.AGENT


@pytest.mark.parametrize("flat", [None, "onehot", "int"])
def test_the_robots_told_observe_the_true_goal_cell(flat):
    kw = {**SMALL, "n_agents": 3, "goal_known_by": (2, 0), "observe_position": True}
    env = mjnav.parallel_env(flat=flat, **kw)
    base = env.unwrapped if flat else env
    for seed in range(3):
        obs, _ = env.reset(seed=seed)
        for _ in range(5):
            goal = base.layout.goal
            for i, agent in enumerate(env.possible_agents):
                cell = obs[agent][env.segments["goal"]] if flat else obs[agent]["goal"]
                assert cell.tolist() == (list(goal) if i in (0, 2) else [NO_GOAL, NO_GOAL])
                assert env.observation_space(agent).contains(obs[agent])
            obs, *_ = env.step({a: env.action_space(a).sample() for a in env.agents})
            if not env.agents:
                break
    assert "goal" not in mjnav.parallel_env(**SMALL).observation_space("robot_0").spaces
    assert "goal" not in mjnav.parallel_env(flat="int", **SMALL).segments


def test_the_flat_goal_segment_follows_position():
    env = mjnav.parallel_env(flat="int", goal_known_by=(0,), observe_position=True, **SMALL)
    assert env.segments["goal"] == slice(27, 29)  # 25 tiles, 2 position, then the goal
    space = env.observation_space("robot_0")
    assert space.low[27:29].tolist() == [NO_GOAL, NO_GOAL] and space.high[27:29].tolist() == [8, 8]


def test_the_horizon_truncates_exactly_at_the_computed_step():
    env = mjnav.parallel_env(layout=ROOM.to_text(), max_steps_factor=2.5, max_steps=100)
    env.reset(seed=0)
    dist = env.layout.distances_to_goal()
    farthest = max(int(dist[s]) for s in env.layout.starts)  # 3 and 3 moves
    assert env.horizon == math.ceil(2.5 * farthest) == 8
    for k in range(1, 9):
        _, _, term, trunc, info = env.step({"robot_0": 1, "robot_1": 1})  # into the wall
        assert not any(term.values()) and all(trunc.values()) == (k == 8)
        assert info["robot_0"]["step"] == k
    assert env.agents == []
    capped = mjnav.parallel_env(layout=ROOM.to_text(), max_steps_factor=2.5, max_steps=5)
    capped.reset(seed=0)
    assert capped.horizon == 5


def test_the_horizon_follows_each_episode_of_drawn_mazes():
    env = mjnav.parallel_env(max_steps_factor=1.5, **SMALL)
    lengths = set()
    for seed in range(6):
        _, info = env.reset(seed=seed)
        farthest = max(i["shortest_path"] for i in info.values())
        steps = 0
        while env.agents:
            _, _, term, trunc, _ = env.step({a: 0 for a in env.agents})  # north, mostly walls
            steps += 1
        if not any(term.values()):
            assert steps == math.ceil(1.5 * farthest)
            lengths.add(steps)
    assert len(lengths) > 1


def test_the_step_cost_is_paid_each_step_until_arrival():
    env = mjnav.parallel_env(layout=ROOM.to_text(), reward_step=-0.01, reward_goal=1.0)
    env.reset(seed=0)
    rewards = [env.step({"robot_0": m, "robot_1": 1})[1] for m in (3, 3, 0, 0)]
    assert [r["robot_1"] for r in rewards] == pytest.approx([-0.01] * 4)
    assert [r["robot_0"] for r in rewards] == pytest.approx([-0.01, -0.01, 0.99, 0.0])


def test_pettingzoo_api_with_every_asymmetry_option():
    kw = {**SMALL, "comm_bits": 3, "goal_seen_by": (1,), "goal_known_by": (0,)}
    parallel_api_test(mjnav.parallel_env(max_steps_factor=2.0, **kw), num_cycles=60)
