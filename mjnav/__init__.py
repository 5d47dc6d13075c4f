"""mjnav: a physics-based multi-robot cooperative navigation benchmark.

``mjnav.parallel_env(backend="grid", **config)`` gives a PettingZoo ``ParallelEnv``;
``mjnav.env(...)`` its AEC form. Keyword arguments fill ``mjnav.world.config.NavConfig``;
``flat="onehot"`` (or ``"int"``) gives the flat ``Box`` observation and flat action of
``mjnav.envs.flat.FlatNavEnv`` for SuperSuit and single-policy trainers.

The names below are loaded on first use, so ``import mjnav.world.maze`` (the pure
world) does not import pettingzoo, gymnasium or MuJoCo.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from mjnav.envs.env import ENV_NAME, CoopNavEnv
    from mjnav.envs.flat import FlatNavEnv
    from mjnav.envs.registry import BACKENDS, env, parallel_env
    from mjnav.world.config import ConfigError, NavConfig
    from mjnav.world.maze import Layout, generate_layout
    from mjnav.world.tiles import Tile

#: public name → module that defines it
_EXPORTS = {
    "ENV_NAME": "mjnav.envs.env",
    "CoopNavEnv": "mjnav.envs.env",
    "FlatNavEnv": "mjnav.envs.flat",
    "BACKENDS": "mjnav.envs.registry",
    "env": "mjnav.envs.registry",
    "parallel_env": "mjnav.envs.registry",
    "ConfigError": "mjnav.world.config",
    "NavConfig": "mjnav.world.config",
    "Layout": "mjnav.world.maze",
    "generate_layout": "mjnav.world.maze",
    "Tile": "mjnav.world.tiles",
}
__all__ = [
    "BACKENDS",
    "ENV_NAME",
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


def __getattr__(name: str) -> Any:
    if name not in _EXPORTS:
        raise AttributeError(f"module 'mjnav' has no attribute {name!r}")
    value = getattr(importlib.import_module(_EXPORTS[name]), name)
    globals()[name] = value  # once loaded, an ordinary module attribute
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_EXPORTS))
