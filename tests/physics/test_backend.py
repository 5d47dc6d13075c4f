"""The MuJoCo backend: model building, single moves, the movement rules, faults, API."""

import math

import numpy as np
import pytest

import mjnav
from mjnav.physics.arena import ArenaBuilder
from mjnav.physics.backend import MujocoBackend
from mjnav.physics.config import PhysicsConfig
from mjnav.physics.frames import cell_center
from mjnav.physics.mj import mujoco
from mjnav.physics.planning import Outcome
from mjnav.world.config import ConfigError, NavConfig
from mjnav.world.maze import Layout, generate_layout

OPEN = Layout.from_text(
    """
    #######
    #.....#
    #..0..#
    #.....#
    #....G#
    #######
    """
)


def backend_for(layout: Layout, **physics) -> MujocoBackend:
    nav = NavConfig(size=layout.shape, n_agents=layout.n_agents)
    backend = MujocoBackend(nav, PhysicsConfig(**physics))
    backend.reset(layout)
    return backend


def test_model_compiles_for_random_layouts():
    rng = np.random.default_rng(3)
    for density in (0.0, 0.15, 0.25):
        for n_agents in (1, 2, 4):
            layout = generate_layout((11, 13), density, n_agents, rng)
            root = ArenaBuilder(layout, PhysicsConfig(), view=7).mjcf_model
            model = mujoco.MjModel.from_xml_string(root.to_xml_string())
            assert model.nu == 2 * n_agents
            assert model.ncam == 1 + 2 * n_agents


@pytest.mark.parametrize("move", [0, 1, 2, 3])
def test_each_direction_moves_one_cell_and_stops_within_tolerance(move):
    backend = backend_for(OPEN)
    start = OPEN.starts[0]
    new, collisions, extra = backend.execute([start], [move], [False])
    expected = (start[0] + (-1, 1, 0, 0)[move], start[1] + (0, 0, -1, 1)[move])
    assert new == [expected] and collisions == [0]
    assert extra[0]["outcome"] == Outcome.MOVED
    x, y, _ = extra[0]["pose"]
    cx, cy = cell_center(expected, OPEN.shape[0], 0.5)
    assert math.hypot(x - cx, y - cy) < PhysicsConfig().position_tolerance
    backend.close()


def test_blocked_move_ends_in_the_origin_cell():
    layout = Layout.from_text(
        """
        #####
        #0#G#
        #...#
        #####
        """
    )
    backend = backend_for(layout)
    for move in (0, 2, 3):  # wall above, left and right
        new, collisions, extra = backend.execute([(1, 1)], [move], [False])
        assert new == [(1, 1)] and collisions == [1]
        assert extra[0]["outcome"] == Outcome.DECLINED_WALL
    backend.close()


def test_bump_into_unseen_wall_returns_to_origin():
    layout = Layout.from_text(
        """
        #####
        #0#G#
        #...#
        #####
        """
    )
    backend = backend_for(layout)
    # Blind the robot: its tiles say floor everywhere, so it drives into the wall.
    backend._tiles = [np.zeros((7, 7), dtype=np.int8)]
    new, collisions, extra = backend.execute([(1, 1)], [3], [False])
    assert new == [(1, 1)] and collisions == [1]
    assert extra[0]["outcome"] == Outcome.BUMPED_RETURNED
    x, y, _ = extra[0]["pose"]
    cx, cy = cell_center((1, 1), layout.shape[0], 0.5)
    assert math.hypot(x - cx, y - cy) < 0.05
    backend.close()


def test_two_robots_targeting_one_cell_both_stay():
    layout = Layout.from_text(
        """
        #######
        #0.1..#
        #....G#
        #######
        """
    )
    backend = backend_for(layout)
    new, collisions, extra = backend.execute([(1, 1), (1, 3)], [3, 2], [False, False])
    assert new == [(1, 1), (1, 3)] and collisions == [1, 1]
    assert [e["outcome"].label for e in extra] == ["blocked", "blocked"]
    backend.close()


def test_follower_enters_the_cell_its_leader_leaves():
    layout = Layout.from_text(
        """
        #######
        #01...#
        #....G#
        #######
        """
    )
    backend = backend_for(layout)
    new, collisions, extra = backend.execute([(1, 1), (1, 2)], [3, 3], [False, False])
    assert new == [(1, 2), (1, 3)] and collisions == [0, 0]
    backend.close()


def test_robots_may_share_the_goal():
    layout = Layout.from_text(
        """
        #####
        #0G1#
        #...#
        #####
        """
    )
    backend = backend_for(layout)
    new, collisions, _ = backend.execute([(1, 1), (1, 3)], [3, 2], [False, False])
    assert new == [(1, 2), (1, 2)] and collisions == [0, 0]
    backend.close()


def test_physics_fault_truncates_the_episode_for_all():
    env = mjnav.parallel_env("mujoco", layout=OPEN.to_text(), n_agents=1, size=7)
    env.reset(seed=0)
    world = env.backend.world
    world.data.qvel[:] = np.nan  # a diverged state: MuJoCo warns and resets it
    _, _, term, trunc, info = env.step({"robot_0": 0})
    assert trunc["robot_0"] and not term["robot_0"]
    assert "physics diverged" in info["robot_0"]["physics_error"]
    assert env.agents == []
    env.close()


def test_a_fault_in_the_middle_of_a_move_is_reported_at_its_end():
    env = mjnav.parallel_env("mujoco", layout=OPEN.to_text(), n_agents=1, size=7)
    env.reset(seed=0)
    ticks = []

    def diverge(backend):
        ticks.append(backend.world.time)
        if len(ticks) == 5:
            backend.world.data.qvel[:] = np.nan

    env.backend.frame_callback = diverge
    start = env.positions
    _, _, _, trunc, info = env.step({"robot_0": 3})
    assert len(ticks) > 5 and trunc["robot_0"]
    assert "physics diverged" in info["robot_0"]["physics_error"]
    assert env.positions == start  # the move did not happen
    env.close()


def test_info_holds_pose_outcome_time_and_true_tiles():
    env = mjnav.parallel_env("mujoco", size=9, return_image=True)
    obs, _ = env.reset(seed=1)
    assert obs["robot_0"]["image"].shape == (56, 56, 3)
    obs, _, _, _, info = env.step({a: 0 for a in env.agents})
    for agent in env.possible_agents:
        assert len(info[agent]["pose"]) == 3
        assert info[agent]["outcome"].label in {"moved", "declined_wall", "blocked", "arrived"}
        assert info[agent]["sim_time"] > 0
        assert info[agent]["tiles_true"].shape == (7, 7)
        assert obs[agent]["image"].dtype == np.uint8
    env.close()


def test_oracle_perception_reads_ground_truth():
    env = mjnav.parallel_env("mujoco", size=9, perception="oracle")
    env.reset(seed=2)
    obs, _, _, _, info = env.step({a: 1 for a in env.agents})
    for agent in env.possible_agents:
        assert np.array_equal(obs[agent]["tiles"], info[agent]["tiles_true"])
    env.close()


def test_unknown_and_misplaced_keys_are_named():
    with pytest.raises(ConfigError, match="'cel_size'.*did you mean 'cell_size'"):
        mjnav.parallel_env("mujoco", cel_size=0.5)
    with pytest.raises(ConfigError, match="cell_size.*backend='mujoco'"):
        mjnav.parallel_env("grid", cell_size=0.5)
    with pytest.raises(ConfigError, match="perception='lidar'"):
        mjnav.parallel_env("mujoco", perception="lidar")


@pytest.mark.parametrize("return_image", [False, True])
def test_parallel_api_test_passes(return_image):
    from pettingzoo.test import parallel_api_test

    env = mjnav.parallel_env("mujoco", size=9, max_steps=40, comm_bits=6, return_image=return_image)
    parallel_api_test(env, num_cycles=60)
    obs, _ = env.reset(seed=0)
    assert ("image" in obs["robot_0"]) == return_image
    assert env.observation_space("robot_0").contains(obs["robot_0"])
    env.close()


def test_robot_constants_match_the_asset():
    from mjnav.physics import constants as K

    layout = generate_layout((7, 7), 0.0, 1, np.random.default_rng(0))
    root = ArenaBuilder(layout, PhysicsConfig(), view=7).mjcf_model
    model = mujoco.MjModel.from_xml_string(root.to_xml_string())
    geom = mujoco.mjtObj.mjOBJ_GEOM
    chassis = model.geom(mujoco.mj_name2id(model, geom, K.scoped(0, K.CHASSIS_GEOM)))
    wheel = model.geom(mujoco.mj_name2id(model, geom, K.scoped(0, "left_wheel_geom")))
    body = mujoco.mjtObj.mjOBJ_BODY
    left = model.body(mujoco.mj_name2id(model, body, K.scoped(0, K.LEFT_WHEEL_BODY)))
    right = model.body(mujoco.mj_name2id(model, body, K.scoped(0, K.RIGHT_WHEEL_BODY)))
    assert chassis.size[0] == pytest.approx(K.ROBOT_RADIUS)
    assert wheel.size[0] == pytest.approx(K.WHEEL_RADIUS)
    assert left.pos[1] - right.pos[1] == pytest.approx(K.WHEEL_BASE)
    margin = 0.5 * PhysicsConfig().cell_size - K.ROBOT_RADIUS
    assert margin > 0.1  # metres of clearance to each cell edge


def test_a_robot_parked_on_the_goal_holds_its_place():
    # robot_0 reaches the goal in one move, then robot_1 shuttles for many steps: the
    # parked robot must not creep (its camera would then see the wrong tiles).
    layout = Layout.from_text(
        """
        #########
        #0G.....#
        #.......#
        #......1#
        #########
        """
    )
    env = mjnav.parallel_env("mujoco", layout=layout.to_text())
    env.reset(seed=0)
    _, _, _, _, info = env.step({"robot_0": 3, "robot_1": 2})
    assert info["robot_0"]["reached_goal"]
    x0, y0, _ = info["robot_0"]["pose"]
    for k in range(16):
        obs, _, _, _, info = env.step({"robot_0": 0, "robot_1": 3 if k % 2 else 2})
        x, y, _ = info["robot_0"]["pose"]
        assert math.hypot(x - x0, y - y0) < 0.02, (
            f"parked robot moved by {math.hypot(x - x0, y - y0):.3f} m"
        )
        assert np.array_equal(obs["robot_0"]["tiles"], info["robot_0"]["tiles_true"])
    env.close()
