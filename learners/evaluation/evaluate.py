"""Evaluation: N seeded episodes of a policy on a PettingZoo env of any backend.

Each episode gives the row of ``learners.evaluation.metrics.episode_metrics`` (the
paper's metrics), and each metric its mean with a 95% interval. Episode k uses seed
``seed + k``, so two policies see the same mazes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from learners.evaluation.metrics import Estimate, episode_metrics, estimate
from mjnav.envs.env import CoopNavEnv


class StepObserver(Protocol):
    """Collects extra per-episode metrics while ``run_episode`` plays (see ``learners.evaluation.transfer``)."""

    def on_reset(self, env: CoopNavEnv, obs: dict, infos: dict) -> None: ...

    def on_step(self, env: CoopNavEnv, actions: dict, obs: dict, infos: dict) -> None: ...

    def metrics(self) -> dict[str, float]: ...


class EpisodePolicy(Protocol):
    def reset(self, layout: Any, infos: dict[str, dict[str, Any]]) -> None: ...

    def act(
        self, observations: dict[str, dict[str, np.ndarray]], infos: dict[str, dict[str, Any]]
    ) -> dict[str, Any]: ...


def run_episode(
    env: CoopNavEnv, policy: EpisodePolicy, seed: int, observer: StepObserver | None = None
) -> dict[str, float]:
    """One episode; the per-episode value of every metric in ``METRICS`` (and the observer's)."""
    obs, infos = env.reset(seed=seed)
    policy.reset(env.layout, infos)
    if observer is not None:
        observer.on_reset(env, obs, infos)
    agents = list(env.possible_agents)
    total = dict.fromkeys(agents, 0.0)
    collisions = 0
    truncated = False
    while env.agents:
        actions = policy.act(obs, infos)
        obs, rewards, _, truncs, infos = env.step(actions)
        if observer is not None:
            observer.on_step(env, actions, obs, infos)
        for a in agents:
            total[a] += rewards[a]
            collisions += infos[a]["collisions"]
        truncated = any(truncs.values())
    row = episode_metrics(
        returns=[total[a] for a in agents],
        truncated=truncated,
        reached=[infos[a]["reached_goal"] for a in agents],
        shortest=[infos[a]["shortest_path"] for a in agents],
        taken=[infos[a]["path_length"] for a in agents],
        length=env.steps,
        collisions=collisions,
    )
    return row if observer is None else {**observer.metrics(), **row}


def evaluate(
    env: CoopNavEnv,
    policy: EpisodePolicy,
    episodes: int,
    seed: int = 0,
    progress: Callable[[Iterable[int]], Iterable[int]] | None = None,
    observer: Callable[[], StepObserver] | None = None,
) -> dict[str, Estimate]:
    """Run ``episodes`` episodes with seeds ``seed, seed+1, ...``; the estimates of every metric.

    ``observer`` makes a fresh ``StepObserver`` per episode whose metrics are added.
    """
    if episodes < 1:
        raise ValueError(f"episodes must be at least 1, got {episodes}")
    indices: Iterable[int] = range(episodes)
    if progress is not None:
        indices = progress(indices)
    rows = [
        run_episode(env, policy, seed + k, None if observer is None else observer())
        for k in indices
    ]
    return {m: estimate(row[m] for row in rows) for m in rows[0]}


def to_json(results: dict[str, Estimate], meta: dict[str, Any]) -> dict[str, Any]:
    return {
        **meta,
        "metrics": {
            k: {
                "mean": v.mean,
                "ci95": None if math.isnan(v.ci95) else v.ci95,
                "n": v.n,
                "values": [round(x, 6) for x in v.values],
            }
            for k, v in results.items()
        },
    }


def write_json(path: str | Path, results: dict[str, Estimate], meta: dict[str, Any]) -> None:
    write_text_atomic(Path(path), json.dumps(to_json(results, meta), indent=2) + "\n")


def write_text_atomic(path: Path, text: str) -> None:
    """Whole or not at all: a writer killed mid-write leaves no file that reads as done
    (``mjnav run`` skips an evaluation whose JSON exists)."""
    path.parent.mkdir(parents=True, exist_ok=True)
    partial = path.with_name(path.name + ".partial")
    partial.write_text(text)
    partial.replace(path)
