"""The env fields a policy is built for: read off the env, compared on resume and on eval."""

from __future__ import annotations

import dataclasses

import pytest

from learners.training.checkpoint import CheckpointError, check_compatible
from learners.training.config import ENV_DERIVED, TrainSpec
from mjnav.experiments.training import check_env_matches
from mjnav.world.config import NavConfig
from mjnav.world.errors import UserError

ENV = NavConfig(size=9, comm_bits=3)
OTHER = {
    "n_agents": 3,
    "view": 5,
    "comm_bits": 4,
    "observe_position": True,
    "goal_known_by": (1,),
}


def test_every_env_derived_key_is_copied_and_compared():
    assert set(ENV_DERIVED) == set(OTHER)
    spec = TrainSpec.build(ENV, {"hidden": 8})
    for key in ENV_DERIVED:
        assert getattr(spec.policy, key) == getattr(ENV, key)
        other = TrainSpec.build(dataclasses.replace(ENV, **{key: OTHER[key]}), {"hidden": 8})
        with pytest.raises(CheckpointError, match=f"env.{key}"):
            check_compatible(spec.to_dict(), other.to_dict())
        with pytest.raises(UserError, match=key):
            check_env_matches(spec.env, other.env)
        with pytest.raises(ValueError, match=key):
            TrainSpec.build(ENV, {key: OTHER[key]})


def test_the_told_goal_round_trips_and_older_configs_read_as_telling_no_one():
    env = dataclasses.replace(ENV, goal_known_by=(1,))
    spec = TrainSpec.build(env, {"hidden": 8})
    again = TrainSpec.from_dict(spec.to_dict())
    assert again == spec and again.policy.goal_known_by == (1,)
    plain = TrainSpec.build(ENV, {"hidden": 8}).to_dict()
    older = {**plain, "env": dict(plain["env"]), "policy": dict(plain["policy"])}
    del older["env"]["goal_known_by"], older["policy"]["goal_known_by"]
    check_compatible(older, plain)  # written before the key: the empty tuple it meant
    check_compatible(plain, older)
    with pytest.raises(CheckpointError, match=r"env.goal_known_by: checkpoint \[\], asked \[1\]"):
        check_compatible(older, spec.to_dict())
