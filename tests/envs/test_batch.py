"""The batch backend agrees with the PettingZoo env step by step, across resets."""

import numpy as np
import pytest

import mjnav
from mjnav.envs.batch import BatchGridWorld, stack_observations
from mjnav.world.config import NavConfig


@pytest.mark.parametrize(
    "config",
    [
        dict(comm_bits=6, max_steps=40, size=9),
        dict(
            comm_bits=10,
            n_agents=3,
            bit_flip_prob=0.2,
            drop_prob=0.1,
            max_steps=60,
            size=11,
            observe_position=True,
            reward_step=-0.01,
            reward_collision=-0.1,
        ),
        dict(n_agents=1, max_steps=30, density=0.25),
        dict(comm_bits=6, max_steps=20, size=9, density=0.1, goal_cells=[[1, 1], [7, 7]]),
        dict(
            n_agents=3,
            comm_bits=2,
            size=9,
            view=5,
            goal_seen_by=[2],
            goal_known_by=[0, 2],
            max_steps_factor=1.5,
            reward_step=-0.02,
        ),
    ],
)
def test_batch_matches_env_step_by_step(config):
    cfg = NavConfig.from_dict(config)
    seeds = [11, 12, 13, 14]
    world = BatchGridWorld(cfg, len(seeds))
    bobs = world.reset(seeds)
    envs = [mjnav.parallel_env(config=cfg) for _ in seeds]
    eobs = [e.reset(seed=s)[0] for e, s in zip(envs, seeds, strict=True)]
    rng = np.random.default_rng(0)
    n, bits, ended = cfg.n_agents, cfg.comm_bits, 0
    for _ in range(150):
        for b, env in enumerate(envs):
            for i, a in enumerate(env.possible_agents):
                assert np.array_equal(bobs.tiles[b, i], eobs[b][a]["tiles"])
                if cfg.has_channel:
                    assert np.array_equal(bobs.messages[b, i], eobs[b][a]["messages"])
                if cfg.observe_position:
                    assert np.array_equal(bobs.position[b, i], eobs[b][a]["position"])
                if cfg.observes_goal:
                    assert np.array_equal(bobs.goal[b, i], eobs[b][a]["goal"])
                else:
                    assert bobs.goal is None and "goal" not in eobs[b][a]
        moves = rng.integers(0, 4, (len(seeds), n))
        msgs = rng.integers(0, 2, (len(seeds), n, bits)).astype(np.uint8) if bits else None
        out = world.step(moves, msgs)
        for b, env in enumerate(envs):
            actions = {
                a: {"move": int(moves[b, i]), **({"message": msgs[b, i]} if bits else {})}
                for i, a in enumerate(env.possible_agents)
            }
            obs, rew, term, trunc, info = env.step(actions)
            for i, a in enumerate(env.possible_agents):
                assert rew[a] == pytest.approx(float(out.rewards[b, i]), abs=1e-6)
                assert info[a]["cell"] == tuple(out.cells[b, i])
                assert info[a]["collisions"] == out.collisions[b, i]
                assert info[a]["path_length"] == out.path_length[b, i]
                assert info[a]["shortest_path"] == out.shortest_path[b, i]
            assert term["robot_0"] == out.terminated[b] and trunc["robot_0"] == out.truncated[b]
            if not env.agents:
                k = list(out.done).index(b)
                for i, a in enumerate(env.possible_agents):
                    assert np.array_equal(out.final_obs.tiles[k, i], obs[a]["tiles"])
                obs, _ = env.reset()
                ended += 1
            eobs[b] = obs
        bobs = out.obs
    assert ended > 0, "the test must cross at least one automatic reset"


def test_batch_rejects_bad_actions():
    world = BatchGridWorld(NavConfig(comm_bits=6), 3)
    with pytest.raises(ValueError, match="before reset"):
        world.step(np.zeros((3, 2), int))
    world.reset(0)
    with pytest.raises(ValueError, match="shape"):
        world.step(np.zeros((2, 2), int), np.zeros((2, 2, 6)))
    with pytest.raises(ValueError, match="0..3"):
        world.step(np.full((3, 2), 4), np.zeros((3, 2, 6)))
    with pytest.raises(ValueError, match="messages of shape"):
        world.step(np.zeros((3, 2), int))
    with pytest.raises(ValueError, match="only 0 and 1"):
        world.step(np.zeros((3, 2), int), np.full((3, 2, 6), 3))
    with pytest.raises(ValueError, match="num_envs"):
        BatchGridWorld(NavConfig(), 0)


def test_stack_observations_stacks_copies_and_agents_in_order():
    config = NavConfig(size=(9, 9), view=5, comm_bits=3, max_steps=12)
    envs = [mjnav.parallel_env(config=config) for _ in range(3)]
    per_copy = [env.reset(seed=s)[0] for s, env in enumerate(envs)]
    agents = ["robot_1", "robot_0"]
    batch = stack_observations(per_copy, agents)
    assert batch.tiles.shape == (3, 2, 5, 5)
    assert batch.messages.shape == (3, 2, 1, 3) and batch.position is None
    np.testing.assert_array_equal(batch.tiles[2, 0], per_copy[2]["robot_1"]["tiles"])
    with pytest.raises(ValueError, match="no 'tiles'"):
        stack_observations([{"robot_0": {"messages": np.zeros(3)}}], ["robot_0"])


def test_a_copy_reset_to_a_seed_plays_that_seeds_episodes():
    cfg = NavConfig(comm_bits=2, max_steps=15, size=9, bit_flip_prob=0.3)
    world = BatchGridWorld(cfg, 3)
    world.reset([1, 2, 3])
    rng = np.random.default_rng(0)

    def act(copies):
        return rng.integers(0, 4, (copies, 2)), rng.integers(0, 2, (copies, 2, 2)).astype(np.uint8)

    for _ in range(4):
        world.step(*act(3))
    before = world.positions[[0, 2]].copy()
    fresh = world.reset_copies([1], [7])
    alone = BatchGridWorld(cfg, 1)
    first = alone.reset([7])
    assert np.array_equal(fresh.tiles, first.tiles) and np.array_equal(
        world.positions[[0, 2]], before
    )
    for _ in range(40):  # across the seed's own automatic resets
        moves, bits = act(3)
        out, ref = world.step(moves, bits), alone.step(moves[1:2], bits[1:2])
        assert np.array_equal(out.obs.tiles[1], ref.obs.tiles[0])
        assert np.array_equal(out.obs.messages[1], ref.obs.messages[0])
        assert out.rewards[1].tolist() == ref.rewards[0].tolist()
    with pytest.raises(ValueError, match="one seed per copy"):
        world.reset_copies([0, 1], [5])
    with pytest.raises(ValueError, match="0..2"):
        world.reset_copies([3], [5])
    with pytest.raises(ValueError, match="before reset"):
        BatchGridWorld(cfg, 2).reset_copies([0], [1])
