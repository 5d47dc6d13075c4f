"""Lockstep against the grid backend: same layouts and moves, same cells; and perception.

Slow (about a minute on one core): 20 layouts × 100 steps at each density. The
information-asymmetry options are checked on a few small mazes, with camera and oracle
perception.
"""

import numpy as np
import pytest

import mjnav
from mjnav.world.maze import Layout
from mjnav.world.tiles import Tile
from tests.physics.lockstep import run_lockstep


@pytest.mark.slow
@pytest.mark.parametrize("density", [0.15, 0.25])
def test_same_cells_as_grid_and_tiles_as_ground_truth(density):
    stats = run_lockstep(20, density, steps=100)
    assert stats.steps >= 2000
    assert stats.agreement >= 0.995, stats.mismatches[:5]
    assert stats.perception >= 0.999


ASYMMETRY = {
    "size": 9,
    "view": 5,
    "density": 0.1,
    "n_agents": 3,
    "goal_seen_by": (0,),
    "goal_known_by": (1, 2),
    "max_steps_factor": 1.5,
    "reward_step": -0.01,
}


@pytest.mark.parametrize("perception", ["camera", "oracle"])
def test_the_asymmetry_options_give_the_grid_s_tiles_goal_cells_rewards_and_horizon(perception):
    """The goal hidden from robots 1 and 2, told to them, a horizon of 1.5 × the farthest
    robot's path and a step cost: every observation, reward and ending as on the grid."""
    grid = mjnav.parallel_env("grid", **ASYMMETRY)
    phys = mjnav.parallel_env("mujoco", perception=perception, **ASYMMETRY)
    rng = np.random.default_rng(3)
    compared = hidden_in_view = truncated = 0
    for seed in range(10):
        gobs, _ = grid.reset(seed=seed)
        pobs, _ = phys.reset(seed=seed)
        assert grid.layout == phys.layout and grid.horizon == phys.horizon
        while True:
            for i, a in enumerate(grid.possible_agents):
                assert np.array_equal(pobs[a]["tiles"], gobs[a]["tiles"]), (seed, a)
                assert np.array_equal(pobs[a]["goal"], gobs[a]["goal"])
                half, (r, c), (gr, gc) = 2, grid.positions[i], grid.layout.goal
                if i > 0 and abs(gr - r) <= half and abs(gc - c) <= half and (r, c) != (gr, gc):
                    hidden_in_view += 1
                    assert not (pobs[a]["tiles"] == Tile.GOAL).any()
            compared += 1
            if not grid.agents or not phys.agents:
                assert not grid.agents and not phys.agents
                break
            actions = {a: int(rng.integers(4)) for a in grid.agents}
            gobs, grew, gterm, gtrunc, _ = grid.step(actions)
            pobs, prew, pterm, ptrunc, _ = phys.step(actions)
            if grid.positions != phys.positions:
                break  # the physics diverged (rare, see the test above): stop this episode
            assert prew == pytest.approx(grew) and pterm == gterm and ptrunc == gtrunc
            truncated += all(gtrunc.values())
    grid.close()
    phys.close()
    assert compared >= 100 and hidden_in_view > 0 and truncated > 0


def test_a_robot_waiting_on_a_goal_hidden_from_a_camera_segments_as_a_robot():
    room = Layout.from_text(
        """
        #######
        #..G..#
        #0...1#
        #######
        """
    )
    env = mjnav.parallel_env("mujoco", layout=room.to_text(), view=5, goal_seen_by=(0,))
    obs, _ = env.reset(seed=0)
    assert (
        obs["robot_0"]["tiles"][1, 4] == Tile.GOAL and obs["robot_1"]["tiles"][1, 0] == Tile.FLOOR
    )
    for move in (3, 3, 0):
        obs, _, _, _, info = env.step({"robot_0": move, "robot_1": 1})
    assert env.arrived == [True, False]
    assert obs["robot_1"]["tiles"][1, 0] == Tile.AGENT
    assert np.array_equal(obs["robot_1"]["tiles"], info["robot_1"]["tiles_true"])
    env.close()
