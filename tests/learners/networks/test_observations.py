"""Observation dicts → tensors, single, batched and listed."""

from __future__ import annotations

import numpy as np
import pytest
import torch

import mjnav
from learners.networks.observations import observation_tensors


@pytest.fixture(scope="module")
def observation():
    env = mjnav.parallel_env(size=9, view=5, comm_bits=3, observe_position=True, n_agents=3)
    obs, _ = env.reset(seed=0)
    return obs["robot_0"]


def test_single_observation_becomes_a_batch_of_one(observation):
    batch = observation_tensors(observation, size=(9, 9))
    assert batch.features.shape == (1, 25, 7) and batch.features.dtype == torch.float32
    assert batch.messages.shape == (1, 6)
    assert batch.position.shape == (1, 2)
    assert torch.all(batch.position.abs() <= 1.0)
    assert len(batch) == 1


def test_batched_dict_and_list_agree(observation):
    listed = observation_tensors([observation, observation], size=(9, 9))
    stacked = {k: np.stack([v, v]) for k, v in observation.items()}
    batched = observation_tensors(stacked, size=(9, 9))
    assert torch.equal(listed.features, batched.features)
    assert torch.equal(listed.messages, batched.messages)
    assert torch.equal(listed.position, batched.position)


def test_position_scaling_maps_the_corners():
    obs = {"tiles": np.zeros((2, 3, 3), np.int8), "position": np.array([[0, 0], [8, 4]], np.int16)}
    batch = observation_tensors(obs, size=(9, 5))
    assert batch.position.tolist() == [[-1.0, -1.0], [1.0, 1.0]]
    assert batch.messages is None


def test_errors_name_the_problem(observation):
    with pytest.raises(ValueError, match="maze size"):
        observation_tensors(observation)
    with pytest.raises(ValueError, match="tiles"):
        observation_tensors({"messages": observation["messages"]})
    with pytest.raises(ValueError, match="keys"):
        observation_tensors([observation, {"tiles": observation["tiles"]}], size=(9, 9))
    with pytest.raises(ValueError, match="empty"):
        observation_tensors([])


def test_last_move_is_one_hot_and_none_is_zeros():
    obs = {"tiles": np.zeros((3, 3, 3), np.int8), "last_move": np.array([2, -1, 0])}
    batch = observation_tensors(obs)
    assert batch.last_move.tolist() == [[0, 0, 1, 0], [0, 0, 0, 0], [1, 0, 0, 0]]
    with pytest.raises(ValueError, match="last_move holds \\[-1, 4\\]"):
        observation_tensors({"tiles": obs["tiles"][:2], "last_move": np.array([4, -1])})


def test_the_goal_is_a_told_flag_and_the_scaled_cell_zeros_when_not_told():
    env = mjnav.parallel_env(size=9, view=5, n_agents=3, goal_known_by=(1,))
    obs, _ = env.reset(seed=2)
    (gr, gc), scale = env.layout.goal, 8.0
    batch = observation_tensors([obs[a] for a in env.possible_agents], size=(9, 9))
    expected = [[0.0, 0.0, 0.0], [1.0, 2 * gr / scale - 1, 2 * gc / scale - 1], [0.0, 0.0, 0.0]]
    assert np.allclose(batch.goal.numpy(), expected)
    assert batch.position is None
    assert observation_tensors(
        obs["robot_0"] | {"goal": np.array([8, 0])}, (9, 9)
    ).goal.tolist() == [[1.0, 1.0, -1.0]]
    with pytest.raises(ValueError, match="'goal': pass the maze size"):
        observation_tensors(obs["robot_1"])
    assert observation_tensors({"tiles": obs["robot_0"]["tiles"]}).goal is None
