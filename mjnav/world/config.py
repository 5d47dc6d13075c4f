"""Configuration of the navigation world: one frozen dataclass for every backend.

Keyword arguments of ``mjnav.parallel_env`` and the ``[env]`` table of a TOML scenario
file both go through ``NavConfig.from_dict``, which rejects unknown keys and wrong
types with an error that names them. A config is never mutated: derive a new one
with ``dataclasses.replace`` or ``NavConfig.from_dict({**asdict(cfg), ...})``.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import tomllib
import types
import typing
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, fields
from fractions import Fraction
from pathlib import Path
from typing import Any, TypeVar

from mjnav.world.maze import Layout


class ConfigError(ValueError):
    """A configuration key or value is not what it should be (a ``ValueError``, so
    callers that catch those keep working)."""


def check(ok: bool, key: str, value: object, expected: str) -> None:
    """Raise ``ConfigError("key=value is invalid: expected ...")`` unless ``ok``: the one
    check of every config dataclass (env, physics, policy, training)."""
    if not ok:
        raise ConfigError(f"{key}={value!r} is invalid: expected {expected}")


#: Widest message the env carries, in bits: a bound on the setting, not a limit of the
#: channel (the paper uses 6, 10 and 12). A learned policy has its own, lower bound
#: (``learners.networks.policy.MAX_MESSAGE_BITS``), since it scores every message.
MAX_COMM_BITS = 32
#: NavConfig fields that fix the agents' observation and action spaces: a policy is built
#: for them and runs only in an env that agrees on each.
SPACE_KEYS = ("n_agents", "view", "comm_bits", "observe_position", "goal_known_by")


@dataclass(frozen=True)
class NavConfig:
    """The navigation world, shared by the grid and MuJoCo backends."""

    size: tuple[int, int] = (15, 15)
    """Maze size (H, W) in cells, border walls included; an int means a square maze."""
    density: float = 0.15
    """Fraction of interior cells that are clutter walls (0.15 train, 0.25 generalization)."""
    n_agents: int = 2
    """Number of robots, named robot_0, robot_1, ..."""
    view: int = 7
    """Side of the egocentric tile view in cells; odd, centred on the agent."""
    max_steps: int = 1024
    """Decision steps before the episode truncates for all agents."""
    comm_bits: int = 0
    """Bits per message (0 disables the channel; the paper uses 6, 10 and 12)."""
    bit_flip_prob: float = 0.0
    """Probability that the channel flips each bit of each delivered message."""
    drop_prob: float = 0.0
    """Probability that a message is lost on one link (it arrives as all zeros)."""
    observe_position: bool = False
    """Add the agent's own (row, col) to its observation as ``position``."""
    reward_goal: float = 1.0
    """Reward an agent receives once, on the step it reaches the goal."""
    reward_team: float = 1.0
    """Reward every agent receives when the last agent reaches the goal."""
    reward_collision: float = 0.0
    """Reward per collision (use a negative value for a penalty)."""
    reward_step: float = 0.0
    """Reward per step for every agent still on its way (negative for a time penalty)."""
    layout: str | None = None
    """A pinned maze in the text form of ``mjnav.world.maze.Layout``; None draws a new one per episode."""
    max_layout_tries: int = 1000
    """Draws before ``generate_layout`` gives up on a density that leaves no solvable maze."""
    goal_cells: tuple[tuple[int, int], ...] | None = None
    """Interior cells (row, col) the goal is drawn from, uniformly per episode; None: any
    interior cell (the paper). For controls where the goal's place is one of a few."""
    goal_seen_by: tuple[int, ...] | None = None
    """Indices of the robots that see the goal in their tiles; None: every robot. In the
    others' views the goal's cell reads as floor (as AGENT while a robot waits on it), on
    every backend; the MuJoCo backend hides the pad from their cameras."""
    goal_known_by: tuple[int, ...] = ()
    """Indices of the robots told the goal's cell from the start, as the speaker of
    PettingZoo MPE's ``simple_speaker_listener`` knows the target: when not empty, every
    observation carries ``goal``, the absolute (row, col) for these robots and (-1, -1)
    for the others (see ``mjnav.envs.spaces``)."""
    max_steps_factor: float | None = None
    """Truncate an episode at ceil(factor × the BFS start-to-goal length of the robot
    farthest from the goal), never later than ``max_steps``; None: ``max_steps`` only."""

    def __post_init__(self) -> None:
        if isinstance(self.size, int) and not isinstance(self.size, bool):
            object.__setattr__(self, "size", (self.size, self.size))
        h, w = self.size
        check(h >= 3 and w >= 3, "size", self.size, "at least (3, 3)")
        check(0.0 <= self.density < 1.0, "density", self.density, "in [0, 1)")
        check(self.n_agents >= 1, "n_agents", self.n_agents, "at least 1")
        check(self.view >= 1 and self.view % 2 == 1, "view", self.view, "an odd integer ≥ 1")
        check(self.max_steps >= 1, "max_steps", self.max_steps, "at least 1")
        check(
            0 <= self.comm_bits <= MAX_COMM_BITS,
            "comm_bits",
            self.comm_bits,
            f"in 0..{MAX_COMM_BITS}",
        )
        check(0.0 <= self.bit_flip_prob <= 1.0, "bit_flip_prob", self.bit_flip_prob, "in [0, 1]")
        check(0.0 <= self.drop_prob <= 1.0, "drop_prob", self.drop_prob, "in [0, 1]")
        check(self.max_layout_tries >= 1, "max_layout_tries", self.max_layout_tries, "≥ 1")
        if self.goal_cells is not None:
            h, w = self.size
            check(
                all(isinstance(cell, (tuple, list)) and len(cell) == 2 for cell in self.goal_cells),
                "goal_cells",
                self.goal_cells,
                "(row, col) pairs",
            )
            cells = tuple((int(r), int(c)) for r, c in self.goal_cells)  # lists from Python
            object.__setattr__(self, "goal_cells", cells)
            check(len(self.goal_cells) > 0, "goal_cells", self.goal_cells, "at least one cell")
            for r, c in self.goal_cells:
                check(
                    1 <= r <= h - 2 and 1 <= c <= w - 2,
                    "goal_cells",
                    self.goal_cells,
                    f"interior cells of the {h}×{w} maze (row 1..{h - 2}, column 1..{w - 2})",
                )
            check(
                len(set(self.goal_cells)) == len(self.goal_cells),
                "goal_cells",
                self.goal_cells,
                "distinct cells",
            )
            check(
                self.layout is None,
                "goal_cells",
                self.goal_cells,
                "None with a pinned layout (its text fixes the goal)",
            )
        for key in ("goal_seen_by", "goal_known_by"):
            self._check_agent_indices(key)
        if self.max_steps_factor is not None:
            factor = self.max_steps_factor
            check(0.0 < factor < math.inf, "max_steps_factor", factor, "a finite number > 0")
        if self.layout is not None:
            try:
                pinned = Layout.from_text(self.layout)
            except ValueError as exc:
                raise ConfigError(f"layout: {exc}") from None
            check(
                pinned.n_agents == self.n_agents,
                "n_agents",
                self.n_agents,
                f"equal to the {pinned.n_agents} starts of the pinned layout",
            )

    def _check_agent_indices(self, key: str) -> None:
        """``key`` holds distinct robot indices in 0..n_agents-1 (stored as a tuple)."""
        value = getattr(self, key)
        if value is None:
            return
        check(
            isinstance(value, (tuple, list)) and all(is_int(i) for i in value),
            key,
            value,
            "a list of robot indices",
        )
        object.__setattr__(self, key, tuple(int(i) for i in value))  # lists from Python
        check(
            all(0 <= i < self.n_agents for i in value),
            key,
            value,
            f"robot indices in 0..{self.n_agents - 1} (n_agents={self.n_agents})",
        )
        check(len(set(value)) == len(value), key, value, "distinct robot indices")

    def sees_goal(self, agent: int) -> bool:
        """Whether robot ``agent`` sees the goal in its tiles (``goal_seen_by``)."""
        return self.goal_seen_by is None or agent in self.goal_seen_by

    def horizon(self, shortest_paths: Iterable[int]) -> int:
        """Steps before an episode whose robots start ``shortest_paths`` moves (BFS) from
        the goal truncates: ``max_steps``, or with ``max_steps_factor`` the ceiling of the
        factor times the longest of them, at most ``max_steps`` (and at least 1). The
        product is exact in decimal (``Fraction`` of the factor's shortest repr), so 1.1 ×
        10 is 11, not 12."""
        if self.max_steps_factor is None:
            return self.max_steps
        farthest = max(shortest_paths, default=0)
        steps = math.ceil(Fraction(repr(self.max_steps_factor)) * farthest)
        return max(1, min(self.max_steps, steps))

    @property
    def pinned_layout(self) -> Layout | None:
        """The parsed ``layout`` text, or None."""
        return None if self.layout is None else Layout.from_text(self.layout)

    @property
    def agent_names(self) -> tuple[str, ...]:
        return tuple(f"robot_{i}" for i in range(self.n_agents))

    @property
    def observes_goal(self) -> bool:
        """Whether observations carry ``goal`` (some robot knows the goal's cell)."""
        return len(self.goal_known_by) > 0

    @property
    def has_channel(self) -> bool:
        """Whether observations carry messages (bits > 0 and someone to talk to)."""
        return self.comm_bits > 0 and self.n_agents > 1

    @classmethod
    def from_dict(cls, values: Mapping[str, Any]) -> NavConfig:
        return from_dict(cls, values)

    @classmethod
    def from_toml(cls, path: str | Path, table: str = "env") -> NavConfig:
        return from_dict(cls, load_toml_table(path, table))


def did_you_mean(name: str, known: Iterable[str]) -> str:
    """`` (did you mean 'x'?)`` for the known name nearest to ``name``, or "" if none is.

    Nearest by spelling (``difflib``), else by initials: ``learning_rate`` finds ``lr``.
    """
    known = list(known)
    close = difflib.get_close_matches(name, known, n=1)
    if not close:
        initials = "".join(word[0] for word in name.split("_") if word)
        close = [k for k in known if len(initials) > 1 and k == initials]
    return f" (did you mean {close[0]!r}?)" if close else ""


T = TypeVar("T")


def from_dict(cls: type[T], values: Mapping[str, Any]) -> T:
    """Build the frozen dataclass ``cls`` from ``values``, checking every key and type."""
    known = {f.name: f for f in fields(cls)}  # type: ignore[arg-type]
    hints = typing.get_type_hints(cls)
    kwargs: dict[str, Any] = {}
    for key, value in values.items():
        if key not in known:
            raise ConfigError(
                f"unknown {cls.__name__} key {key!r}{did_you_mean(key, known)}; "
                f"known keys: {', '.join(known)}"
            )
        kwargs[key] = coerce(key, value, hints[key])
    return cls(**kwargs)


def coerce(key: str, value: Any, annotation: Any) -> Any:
    """Check ``value`` against a field annotation; ints are accepted for floats."""
    origin = typing.get_origin(annotation)
    args = typing.get_args(annotation)
    if origin in (typing.Union, types.UnionType):
        if value is None and type(None) in args:
            return None
        errors = []
        for member in (a for a in args if a is not type(None)):
            try:
                return coerce(key, value, member)
            except ConfigError as exc:
                errors.append(str(exc).split("expected ", 1)[-1])
        raise ConfigError(f"{key}={value!r} has the wrong type: expected {' or '.join(errors)}")
    if origin is tuple:
        if key == "size" and is_int(value):
            value = (value, value)
        if len(args) == 2 and args[1] is Ellipsis:
            if not isinstance(value, (tuple, list)):
                raise ConfigError(f"{key}={value!r} has the wrong type: expected a list")
            return tuple(coerce(key, v, args[0]) for v in value)
        if not isinstance(value, (tuple, list)) or len(value) != len(args):
            # size also takes one integer (a square maze)
            what = "an integer or two integers" if key == "size" else f"{len(args)} values"
            raise ConfigError(f"{key}={value!r} has the wrong type: expected {what}")
        return tuple(coerce(key, v, a) for v, a in zip(value, args, strict=True))
    if origin is dict:
        if not isinstance(value, Mapping):
            raise ConfigError(f"{key}={value!r} has the wrong type: expected a table")
        return dict(value)
    if annotation is bool:
        if not isinstance(value, bool):
            raise ConfigError(f"{key}={value!r} has the wrong type: expected true or false")
        return value
    if annotation is int:
        if not is_int(value):
            raise ConfigError(f"{key}={value!r} has the wrong type: expected an integer")
        return int(value)
    if annotation is float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"{key}={value!r} has the wrong type: expected a number")
        if value != value:  # NaN
            raise ConfigError(f"{key}={value!r} is invalid: expected a number, not NaN")
        return float(value)
    if annotation is str:
        if not isinstance(value, str):
            raise ConfigError(f"{key}={value!r} has the wrong type: expected a string")
        return value
    raise TypeError(f"no coercion for field {key!r} of type {annotation!r}")


def is_int(value: Any) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def load_toml_table(path: str | Path, table: str) -> dict[str, Any]:
    """Read one table of a TOML file; a missing file or table raises ``ConfigError``."""
    path = Path(path)
    if not path.is_file():
        raise ConfigError(f"config file {str(path)!r} does not exist")
    try:
        data = tomllib.loads(path.read_text())
    except tomllib.TOMLDecodeError as exc:
        raise ConfigError(f"{path}: not valid TOML: {exc}") from None
    if table not in data:
        raise ConfigError(f"{path}: no [{table}] table")
    if not isinstance(data[table], dict):
        raise ConfigError(f"{path}: [{table}] must be a table")
    return data[table]


def as_dict(config: Any) -> dict[str, Any]:
    """A plain dict of a config dataclass (tuples as lists), for JSON and TOML output."""
    out = dataclasses.asdict(config)
    return {k: list(v) if isinstance(v, tuple) else v for k, v in out.items()}
