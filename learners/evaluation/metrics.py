"""The per-episode metric row, and the 95% intervals of a metric over episodes.

Per episode (``episode_metrics``): average reward per agent, timeout (the episode
truncated before every agent arrived: the paper's failure rate), team success,
per-agent success, length, SPL (Anderson et al. 2018, averaged over agents:
S · ℓ / max(p, ℓ), ℓ the BFS start-to-goal length, p the moves the agent made) and
collisions (summed over agents). Every evaluator and the training workers' episode
statistics build their rows here: on one env (``learners.evaluation.evaluate``), on
the grid batch (``learners.evaluation.batch``) and in training
(``learners.training.worker``, through ``batch_episode_metrics``).

Each metric is reported as its mean and the half-width of a 95% normal-approximation
confidence interval, ``1.96 · s / √n`` (s the sample standard deviation).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

from mjnav.envs.batch import BatchStep

METRICS = (
    "reward",
    "timeout",
    "team_success",
    "agent_success",
    "episode_length",
    "spl",
    "collisions",
)


@dataclass(frozen=True)
class Estimate:
    mean: float
    ci95: float
    n: int
    values: tuple[float, ...] = field(default=(), repr=False, compare=False)
    """The per-episode values, in episode order (episode k had seed ``seed + k``): what a
    bootstrap over episodes resamples (``learners.evaluation.stats``)."""

    def __str__(self) -> str:
        return f"{self.mean:.3f} ± {self.ci95:.3f}"


def estimate(values: Iterable[float]) -> Estimate:
    x = np.asarray(list(values), dtype=np.float64)
    if x.size == 0:
        raise ValueError("cannot estimate a metric from zero episodes")
    half = 1.96 * x.std(ddof=1) / math.sqrt(x.size) if x.size > 1 else float("nan")
    return Estimate(float(x.mean()), float(half), int(x.size), tuple(x.tolist()))


def spl(success: bool, shortest: int, taken: int) -> float:
    """Success weighted by path length for one agent: S · ℓ / max(p, ℓ)."""
    if not success:
        return 0.0
    if shortest == 0:
        return 1.0
    return shortest / max(taken, shortest)


def episode_metrics(
    returns: Sequence[float],
    truncated: bool,
    reached: Sequence[bool],
    shortest: Sequence[int],
    taken: Sequence[int],
    length: int,
    collisions: float,
) -> dict[str, float]:
    """One episode's value of every metric in ``METRICS``.

    Args:
        returns: each agent's summed reward.
        truncated: the episode ended at ``max_steps`` (or on a physics fault).
        reached: each agent is on the goal at the end.
        shortest, taken: each agent's BFS start-to-goal length and the moves it made.
        length: decision steps of the episode.
        collisions: collisions of all agents over the episode.
    """
    spls = [spl(bool(r), int(s), int(p)) for r, s, p in zip(reached, shortest, taken, strict=True)]
    return {
        "reward": float(np.mean(returns)),
        "timeout": float(truncated),
        "team_success": float(all(bool(r) for r in reached)),
        "agent_success": float(np.mean([bool(r) for r in reached])),
        "episode_length": float(length),
        "spl": float(np.mean(spls)),
        "collisions": float(collisions),
    }


def batch_episode_metrics(
    step: BatchStep, copy: int, returns: np.ndarray, collisions: float
) -> dict[str, float]:
    """``episode_metrics`` of copy ``copy`` of a batch step that ended its episode;
    ``returns`` (N,) and ``collisions`` are that episode's sums."""
    return episode_metrics(
        returns=returns,
        truncated=bool(step.truncated[copy]),
        reached=step.reached_goal[copy],
        shortest=step.shortest_path[copy],
        taken=step.path_length[copy],
        length=int(step.episode_steps[copy]),
        collisions=collisions,
    )
