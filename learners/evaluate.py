"""Evaluation: N seeded episodes of a policy, the paper's metrics with 95% intervals.

Per episode: average reward per agent, timeout (the episode truncated before every
agent arrived: the paper's failure rate), team success, per-agent success, length,
SPL (Anderson et al. 2018, averaged over agents: S · ℓ / max(p, ℓ), ℓ the BFS start-to-
goal length, p the moves the agent made) and collisions (summed over agents).

Each metric is reported as its mean and the half-width of a 95% normal-approximation
confidence interval, ``1.96 · s / √n`` (s the sample standard deviation).
Episode k uses seed ``seed + k``, so two policies see the same mazes.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from mjnav.env import CoopNavEnv

METRICS = (
    "reward",
    "timeout",
    "team_success",
    "agent_success",
    "episode_length",
    "spl",
    "collisions",
)


class StepObserver(Protocol):
    """Collects extra per-episode metrics while ``run_episode`` plays (see ``learners.transfer``)."""

    def on_reset(self, env: CoopNavEnv, obs: dict, infos: dict) -> None: ...

    def on_step(self, env: CoopNavEnv, actions: dict, obs: dict, infos: dict) -> None: ...

    def metrics(self) -> dict[str, float]: ...


class EpisodePolicy(Protocol):
    def reset(self, layout: Any, infos: dict[str, dict[str, Any]]) -> None: ...

    def act(
        self, observations: dict[str, dict[str, np.ndarray]], infos: dict[str, dict[str, Any]]
    ) -> dict[str, Any]: ...


@dataclass(frozen=True)
class Estimate:
    mean: float
    ci95: float
    n: int

    def __str__(self) -> str:
        return f"{self.mean:.3f} ± {self.ci95:.3f}"


def estimate(values: Iterable[float]) -> Estimate:
    x = np.asarray(list(values), dtype=np.float64)
    if x.size == 0:
        raise ValueError("cannot estimate a metric from zero episodes")
    half = 1.96 * x.std(ddof=1) / math.sqrt(x.size) if x.size > 1 else float("nan")
    return Estimate(float(x.mean()), float(half), int(x.size))


def spl(success: bool, shortest: int, taken: int) -> float:
    """Success weighted by path length for one agent: S · ℓ / max(p, ℓ)."""
    if not success:
        return 0.0
    if shortest == 0:
        return 1.0
    return shortest / max(taken, shortest)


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
    arrived = [infos[a]["reached_goal"] for a in agents]
    spls = [
        spl(infos[a]["reached_goal"], infos[a]["shortest_path"], infos[a]["path_length"])
        for a in agents
    ]
    extra = {} if observer is None else observer.metrics()
    return {
        **extra,
        "reward": float(np.mean(list(total.values()))),
        "timeout": float(truncated),
        "team_success": float(all(arrived)),
        "agent_success": float(np.mean(arrived)),
        "episode_length": float(env.steps),
        "spl": float(np.mean(spls)),
        "collisions": float(collisions),
    }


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
            k: {"mean": v.mean, "ci95": None if math.isnan(v.ci95) else v.ci95, "n": v.n}
            for k, v in results.items()
        },
    }


def write_json(path: str | Path, results: dict[str, Estimate], meta: dict[str, Any]) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(json.dumps(to_json(results, meta), indent=2) + "\n")
