"""What every table of a report shares: a metric across seeds, a cell, an evaluation's settings.

Across seeds, a table cell is the mean of the per-seed means ± the half-width of its 95%
t interval, t(0.975, n − 1)·s/√n (``learners.evaluation.stats.t_half_width``: the seeds
are the units, and with 3 of them t is 4.30, not 1.96); with one seed it is that seed's
mean ± its per-episode 95% interval.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from learners.evaluation.stats import t_half_width

#: eval name → variant → seed → the JSON of ``learners.evaluation.evaluate.write_json``
Evals = dict[str, dict[str, dict[int, dict[str, Any]]]]


def across_seeds(per_seed: Sequence[dict[str, Any]], metric: str) -> tuple[float, float, int]:
    """Mean and 95% half-width of a metric over seeds (see the module docstring)."""
    values = [s["metrics"][metric] for s in per_seed if metric in s["metrics"]]
    if not values:
        return math.nan, math.nan, 0
    means = np.array([v["mean"] for v in values], dtype=float)
    if len(means) == 1:
        ci = values[0].get("ci95")
        return float(means[0]), math.nan if ci is None else float(ci), 1
    return float(means.mean()), t_half_width(means), len(means)


def fmt(mean: float, ci: float) -> str:
    """A table cell: ``mean ± ci``, the mean alone without an interval, – without a mean."""
    if math.isnan(mean):
        return "–"
    return f"{mean:.3f}" if math.isnan(ci) else f"{mean:.3f} ± {ci:.3f}"


def first_meta(per_variant: dict[str, dict[int, dict[str, Any]]]) -> dict[str, Any]:
    """The JSON of an evaluation's first variant and seed (its settings are shared)."""
    return next(iter(next(iter(per_variant.values())).values()))
