"""mjnav: a physics-based multi-robot cooperative navigation benchmark.

``mjnav.parallel_env(backend="grid", **config)`` gives a PettingZoo ``ParallelEnv``;
``mjnav.env(...)`` its AEC form. Keyword arguments fill ``mjnav.config.NavConfig``.
"""

from __future__ import annotations

from typing import Any

from mjnav.config import ConfigError, NavConfig
from mjnav.env import ENV_NAME, CoopNavEnv
from mjnav.maze import Layout, generate_layout
from mjnav.tiles import Tile

__all__ = [
    "ENV_NAME",
    "BACKENDS",
    "ConfigError",
    "CoopNavEnv",
    "Layout",
    "NavConfig",
    "Tile",
    "env",
    "generate_layout",
    "parallel_env",
]

BACKENDS = ("grid",)


def parallel_env(
    backend: str = "grid",
    config: NavConfig | None = None,
    render_mode: str | None = None,
    **overrides: Any,
) -> CoopNavEnv:
    """The cooperative navigation env as a PettingZoo ``ParallelEnv``.

    Args:
        backend: ``"grid"`` (the fast GridWorld twin).
        config: a full ``NavConfig``; keyword ``overrides`` replace its fields.
        render_mode: None or ``"rgb_array"``.
    """
    if backend not in BACKENDS:
        raise ConfigError(f"unknown backend {backend!r}; expected one of {BACKENDS}")
    base = {} if config is None else {k: getattr(config, k) for k in config.__dataclass_fields__}
    cfg = NavConfig.from_dict({**base, **overrides})
    from mjnav.grid_backend import GridBackend

    return CoopNavEnv(cfg, GridBackend(cfg), render_mode=render_mode)


def env(
    backend: str = "grid",
    config: NavConfig | None = None,
    render_mode: str | None = None,
    **overrides: Any,
):
    """The AEC form of ``parallel_env`` (PettingZoo's ``parallel_to_aec``)."""
    from pettingzoo.utils.conversions import parallel_to_aec

    return parallel_to_aec(parallel_env(backend, config, render_mode, **overrides))
