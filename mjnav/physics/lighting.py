"""Per-episode light variation of a compiled arena: intensity, colour, direction.

The scene is lit by MuJoCo's headlight (ambient and diffuse, moving with the camera)
and one directional sun (``mjnav.physics.arena``). ``vary_lights`` changes them on the
compiled model, before any renderer reads it, with draws from the episode's generator,
as ``PhysicsConfig.light_jitter``, ``light_tint`` and ``light_tilt`` ask. With all
three at 0 it draws nothing and changes nothing.
"""

from __future__ import annotations

import math

import numpy as np

from mjnav.physics.config import PhysicsConfig


def vary_lights(model: object, config: PhysicsConfig, rng: np.random.Generator) -> None:
    """Scale, tint and tilt the lights of ``model`` (an ``mujoco.MjModel``) in place."""
    if not (config.light_jitter or config.light_tint or config.light_tilt):
        return
    intensity = rng.uniform(1 - config.light_jitter, 1 + config.light_jitter)
    tint = rng.uniform(1 - config.light_tint, 1 + config.light_tint, size=3)
    scale = np.clip(intensity * tint, 0.0, None)
    headlight = model.vis.headlight  # type: ignore[attr-defined]
    headlight.ambient = np.clip(np.asarray(headlight.ambient) * scale, 0.0, 1.0)
    headlight.diffuse = np.clip(np.asarray(headlight.diffuse) * scale, 0.0, 1.0)
    diffuse = model.light_diffuse  # type: ignore[attr-defined]
    diffuse[:] = np.clip(diffuse * scale, 0.0, 1.0)
    if config.light_tilt:
        angle = rng.uniform(0.0, config.light_tilt)
        azimuth = rng.uniform(-math.pi, math.pi)
        directions = model.light_dir  # type: ignore[attr-defined]
        for i in range(len(directions)):
            d = directions[i] / np.linalg.norm(directions[i])
            # Rotate by ``angle`` towards the horizontal direction ``azimuth``.
            side = np.array([math.cos(azimuth), math.sin(azimuth), 0.0])
            side -= d * float(side @ d)
            norm = np.linalg.norm(side)
            if norm > 1e-9:
                directions[i] = d * math.cos(angle) + side / norm * math.sin(angle)
