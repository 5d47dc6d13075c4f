"""Config coercion: unions, variadic tuples, TOML-style lists, and the errors."""

from dataclasses import dataclass

import pytest

from mjnav.world.config import MAX_COMM_BITS, ConfigError, NavConfig, as_dict, from_dict


@dataclass(frozen=True)
class Example:
    names: str | tuple[str, ...] = "all"
    pair: tuple[float, float] = (0.0, 1.0)
    maybe: int | None = None


def test_unions_try_each_member():
    assert from_dict(Example, {"names": "local8"}).names == "local8"
    assert from_dict(Example, {"names": ["a", "b"]}).names == ("a", "b")
    assert from_dict(Example, {"pair": [1, 2.5]}).pair == (1.0, 2.5)
    assert from_dict(Example, {"maybe": None}).maybe is None
    with pytest.raises(
        ConfigError, match="names=3 has the wrong type: expected a string or a list"
    ):
        from_dict(Example, {"names": 3})
    with pytest.raises(ConfigError, match="pair=.* expected 2 values"):
        from_dict(Example, {"pair": [1.0]})


def test_round_trip_through_a_plain_dict():
    cfg = NavConfig(size=(9, 11), comm_bits=6, layout=None)
    assert NavConfig.from_dict(as_dict(cfg)) == cfg


def test_an_int_size_means_a_square_maze():
    assert NavConfig(size=7).size == (7, 7)


def test_goal_cells_come_from_toml_lists_and_are_checked():
    cfg = NavConfig.from_dict({"size": 9, "goal_cells": [[1, 1], [7, 7]]})
    assert cfg.goal_cells == ((1, 1), (7, 7))
    assert NavConfig.from_dict(as_dict(cfg)) == cfg
    with pytest.raises(ConfigError, match=r"goal_cells=.* expected interior cells of the 9×9"):
        NavConfig(size=9, goal_cells=((0, 1),))
    with pytest.raises(ConfigError, match="expected distinct cells"):
        NavConfig(size=9, goal_cells=((1, 1), (1, 1)))
    with pytest.raises(ConfigError, match="expected at least one cell"):
        NavConfig(size=9, goal_cells=())
    with pytest.raises(ConfigError, match="goal_cells=.* has the wrong type"):
        NavConfig.from_dict({"goal_cells": [[1, 2, 3]]})
    assert NavConfig(size=9, goal_cells=[[2, 3]]).goal_cells == ((2, 3),)  # lists, from Python
    with pytest.raises(ConfigError, match=r"goal_cells=.* expected \(row, col\) pairs"):
        NavConfig(size=9, goal_cells=[[1, 2, 3]])
    with pytest.raises(ConfigError, match=r"expected \(row, col\) pairs"):
        NavConfig(size=9, goal_cells=[1, 2])
    with pytest.raises(ConfigError, match="None with a pinned layout"):
        NavConfig(n_agents=1, goal_cells=((1, 1),), layout="#####\n#0.G#\n#####")


def test_comm_bits_are_bounded_by_the_named_limit():
    assert NavConfig(comm_bits=MAX_COMM_BITS).comm_bits == MAX_COMM_BITS
    with pytest.raises(ConfigError, match=f"comm_bits={MAX_COMM_BITS + 1}.*0..{MAX_COMM_BITS}"):
        NavConfig(comm_bits=MAX_COMM_BITS + 1)


@pytest.mark.parametrize("key", ["goal_seen_by", "goal_known_by"])
def test_robot_index_lists_are_checked(key):
    cfg = NavConfig.from_dict({"n_agents": 3, key: [2, 0]})
    assert getattr(cfg, key) == (2, 0)
    assert NavConfig.from_dict(as_dict(cfg)) == cfg
    assert getattr(NavConfig(n_agents=3, **{key: [1]}), key) == (1,)  # lists, from Python
    with pytest.raises(
        ConfigError, match=rf"{key}=\(3,\) is invalid: expected robot indices in 0..2"
    ):
        NavConfig(n_agents=3, **{key: (3,)})
    with pytest.raises(ConfigError, match=rf"{key}=\(-1,\) is invalid: expected robot indices"):
        NavConfig(**{key: (-1,)})
    with pytest.raises(ConfigError, match=rf"{key}=\(1, 1\) is invalid: expected distinct"):
        NavConfig(**{key: (1, 1)})
    with pytest.raises(ConfigError, match=rf"{key}=\(True,\) is invalid: expected a list of robot"):
        NavConfig(**{key: (True,)})
    with pytest.raises(ConfigError, match=f"{key}=1 has the wrong type: expected a list"):
        NavConfig.from_dict({key: 1})


def test_the_defaults_show_and_tell_as_before():
    cfg = NavConfig()
    assert all(cfg.sees_goal(i) for i in range(cfg.n_agents)) and not cfg.observes_goal
    assert cfg.horizon([3, 40]) == cfg.max_steps
    cfg = NavConfig(n_agents=3, goal_seen_by=(), goal_known_by=(1,))
    assert not any(cfg.sees_goal(i) for i in range(3)) and cfg.observes_goal


def test_the_horizon_is_the_exact_ceiling_of_the_factor_times_the_farthest_path():
    assert NavConfig(max_steps_factor=1.1).horizon([10, 4]) == 11  # 1.1 × 10 in floats: 11.000…2
    assert NavConfig(max_steps_factor=1.5).horizon([3, 7]) == 11  # ceil(10.5)
    assert NavConfig(max_steps_factor=2.0).horizon([7]) == 14
    assert NavConfig(max_steps=12, max_steps_factor=2.0).horizon([7]) == 12  # capped
    assert NavConfig(max_steps_factor=0.01).horizon([1]) == 1
    for bad in (0.0, -1.0, float("inf")):
        with pytest.raises(
            ConfigError, match=f"max_steps_factor={bad} is invalid: expected a finite"
        ):
            NavConfig(max_steps_factor=bad)
    with pytest.raises(ConfigError, match="max_steps_factor='2' has the wrong type"):
        NavConfig.from_dict({"max_steps_factor": "2"})
