"""mjnav: a physics-based multi-robot cooperative navigation benchmark.

``mjnav.parallel_env(backend="grid", **config)`` gives a PettingZoo ``ParallelEnv``;
``mjnav.env(...)`` its AEC form. Keyword arguments fill ``mjnav.config.NavConfig``;
``flat="onehot"`` (or ``"int"``) gives the flat ``Box`` observation and flat action of
``mjnav.flat.FlatNavEnv`` for SuperSuit and single-policy trainers.
"""

from __future__ import annotations

from typing import Any

from mjnav.config import ConfigError, NavConfig
from mjnav.env import ENV_NAME, CoopNavEnv
from mjnav.flat import TILE_ENCODINGS, FlatNavEnv
from mjnav.maze import Layout, generate_layout
from mjnav.tiles import Tile

__all__ = [
    "ENV_NAME",
    "BACKENDS",
    "ConfigError",
    "CoopNavEnv",
    "FlatNavEnv",
    "Layout",
    "NavConfig",
    "Tile",
    "env",
    "generate_layout",
    "parallel_env",
]

BACKENDS = ("grid", "mujoco")


def parallel_env(
    backend: str = "grid",
    config: NavConfig | None = None,
    render_mode: str | None = None,
    physics: Any = None,
    flat: str | None = None,
    **overrides: Any,
) -> CoopNavEnv | FlatNavEnv:
    """The cooperative navigation env as a PettingZoo ``ParallelEnv``.

    Args:
        backend: ``"grid"`` (the fast GridWorld twin) or ``"mujoco"`` (the physics twin).
        config: a full ``NavConfig``; keyword ``overrides`` replace its fields.
        render_mode: None or ``"rgb_array"``.
        physics: a full ``mjnav.physics.config.PhysicsConfig`` (mujoco only); keyword
            overrides that name its fields replace them.
        flat: None for the ``Dict`` spaces; ``"onehot"`` or ``"int"`` for a flat float32
            ``Box`` observation with the tiles in that encoding and a ``Discrete`` /
            ``MultiDiscrete`` action (``mjnav.flat.FlatNavEnv``).
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
    if flat is not None and flat not in TILE_ENCODINGS:
        raise ConfigError(
            f"flat={flat!r} is not a tile encoding: expected None or one of {TILE_ENCODINGS}"
        )
    # PhysicsConfig lives in a module that does not import MuJoCo.
    from mjnav.physics.config import PHYSICS_KEYS, PhysicsConfig, split_overrides

    nav_keys, phys_keys = split_overrides(overrides, backend)
    if physics is not None and backend != "mujoco":
        raise ConfigError(f"physics= needs backend='mujoco', got {backend!r}")
    base = {} if config is None else {k: getattr(config, k) for k in config.__dataclass_fields__}
    cfg = NavConfig.from_dict({**base, **nav_keys})
    if backend == "mujoco":
        from mjnav.physics.backend import MujocoBackend

        pbase = {} if physics is None else {k: getattr(physics, k) for k in PHYSICS_KEYS}
        pcfg = PhysicsConfig.from_dict({**pbase, **phys_keys})
        env = CoopNavEnv(cfg, MujocoBackend(cfg, pcfg), render_mode=render_mode)
    else:
        from mjnav.grid_backend import GridBackend

        env = CoopNavEnv(cfg, GridBackend(cfg), render_mode=render_mode)
    return env if flat is None else FlatNavEnv(env, tiles=flat)


def env(
    backend: str = "grid",
    config: NavConfig | None = None,
    render_mode: str | None = None,
    physics: Any = None,
    flat: str | None = None,
    **overrides: Any,
):
    """The AEC form of ``parallel_env`` (PettingZoo's ``parallel_to_aec``)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(backend, config, render_mode, physics, flat, **overrides))
