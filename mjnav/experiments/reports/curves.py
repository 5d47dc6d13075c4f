"""The training curves of a report: metrics.csv read per seed, the mean over seeds, the plots.

``curve_<metric>.png`` (and ``curve_<metric>_time.png``, against wall time): a metric of
the periodic evaluations against training steps, one line per variant, the mean over
seeds with its 95% interval as bars and shaded (clipped to [0, 1] for a fraction such as
team success; Fig. 2 and 5a: average reward; Fig. 5b: timeout). The held-out evaluation
of the final policies (``held_out``) is a diamond with its interval at the last point;
baselines are dashed lines.
"""

from __future__ import annotations

import csv
import math
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learners.evaluation.stats import t_half_width
from mjnav.experiments.reports.tables import Evals, across_seeds
from mjnav.experiments.reports.verdicts import RunFileError, read_run_json

#: variant → seed → rows of metrics.csv (floats)
Curves = dict[str, dict[int, list[dict[str, float]]]]

FRACTIONS = ("timeout", "team_success", "agent_success", "spl")
"""Metrics bounded by [0, 1]: their curves' shaded intervals are clipped to it (two seeds'
t-interval easily reaches past 1)."""

X_LABELS = {
    "step": "training steps (decision steps over all env copies)",
    "wall_seconds": "training wall time (s)",
}


def pyplot() -> Any:
    """matplotlib's pyplot on the Agg backend."""
    # Imported on first use: matplotlib costs most of a second, which `mjnav --help`
    # and the runner's training phases need not pay.
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def read_curves(run_dir: Path) -> Curves:
    """variant → seed → rows of metrics.csv (floats).

    A seed still training is left out where another seed of its variant has finished
    (``train_done.json``): curves and comparisons are over finished runs, at the steps
    they all have, and a half-run would cut them short.
    """
    curves: Curves = defaultdict(dict)
    finished: dict[str, set[int]] = defaultdict(set)
    for path in sorted(run_dir.glob("*/seed_*/metrics.csv")):
        variant, seed = path.parts[-3], int(path.parts[-2].removeprefix("seed_"))
        with path.open(newline="") as f:
            rows = [{k: _float(v) for k, v in r.items()} for r in csv.DictReader(f)]
        for line, row in enumerate(rows, start=2):  # line 1 is the header
            if not math.isfinite(row.get("step", math.nan)):
                raise RunFileError(f"{str(path)!r} line {line}: no step number (a damaged file?)")
        if rows:
            curves[variant][seed] = rows
            if (path.parent / "train_done.json").exists():
                finished[variant].add(seed)
    return {
        v: {s: rows for s, rows in per_seed.items() if not finished[v] or s in finished[v]}
        for v, per_seed in curves.items()
    }


def _float(value: str) -> float:
    try:
        return float(value)
    except (TypeError, ValueError):
        return math.nan


def curve_stats(
    per_seed: dict[int, list[dict[str, float]]], metric: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps, mean and 95% half-width of a metric at the steps every seed evaluated."""
    steps = sorted(set.intersection(*[{r["step"] for r in rows} for rows in per_seed.values()]))
    table = np.array(
        [
            [next(r[metric] for r in rows if r["step"] == s) for s in steps]
            for rows in per_seed.values()
        ]
    )
    mean = table.mean(axis=0)
    if len(table) > 1:
        ci = np.array([t_half_width(column) for column in table.T])
    else:  # one seed: the interval of its evaluation episodes, as metrics.csv records it
        rows = next(iter(per_seed.values()))
        ci = np.array(
            [next(r.get(f"{metric}_ci95", 0.0) for r in rows if r["step"] == s) for s in steps]
        )
        ci = np.nan_to_num(ci)
    return np.array(steps), mean, ci


def curve_band(metric: str, mean: np.ndarray, ci: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The shaded interval of a curve, ``mean ± ci``, clipped to [0, 1] for ``FRACTIONS``."""
    low, high = mean - ci, mean + ci
    if metric in FRACTIONS:
        return np.clip(low, 0.0, 1.0), np.clip(high, 0.0, 1.0)
    return low, high


@dataclass(frozen=True)
class HeldOut:
    """A variant's held-out evaluation: the first (by name) on its training env and
    backend with the channel intact, played by the final policies."""

    name: str
    per_seed: list[dict[str, Any]]
    """The evaluation's JSON of each seed on the curves."""

    def episodes(self, metric: str) -> int:
        """Episodes per seed behind ``metric`` (0 where the evaluation lacks it)."""
        return int(self.per_seed[0]["metrics"].get(metric, {}).get("n", 0))


def held_out(run_dir: Path, curves: Curves, evals: Evals) -> dict[str, HeldOut]:
    """variant → its held-out evaluation, for the variants that have one."""
    found = {}
    for variant, per_seed in curves.items():
        config_path = run_dir / variant / f"seed_{min(per_seed)}" / "config.json"
        if not config_path.exists():
            continue
        config = read_run_json(config_path)
        for name in sorted(evals):
            runs = evals[name].get(variant, {})
            seeds = [s for s in sorted(per_seed) if s in runs]
            if not seeds:
                continue
            meta = runs[seeds[0]]
            if (
                meta.get("channel", "intact") == "intact"
                and meta.get("backend") == config.get("backend")
                and meta.get("env") == config.get("env")
            ):
                found[variant] = HeldOut(name, [runs[s] for s in seeds])
                break
    return found


def _held_label(held: HeldOut, metric: str) -> str:
    n = held.episodes(metric)
    return f"held-out evaluation ({n:,} episodes)" if n else "held-out evaluation"


def plot_curves(
    curves: Curves,
    metric: str,
    path: Path,
    title: str,
    x: str = "step",
    baselines: dict[str, float] | None = None,
    held: dict[str, HeldOut] | None = None,
) -> bool:
    """Each variant's curve of ``metric`` against ``x`` (a metrics.csv column), each point
    with its interval, the held-out evaluation (``held``) as a diamond with its interval
    at the last point, baselines (name → value) as horizontal lines."""
    plt = pyplot()
    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=100)
    drawn = False
    labelled = False  # one legend entry for every variant's diamond
    for variant, per_seed in curves.items():
        if not all(metric in rows[0] for rows in per_seed.values()):
            continue
        steps, mean, ci = curve_stats(per_seed, metric)
        if steps.size == 0:
            continue
        if x != "step":  # the mean over seeds of x at each common step
            steps = np.array(
                [
                    np.mean(
                        [
                            next(r.get(x, math.nan) for r in rows if r["step"] == s)
                            for rows in per_seed.values()
                        ]
                    )
                    for s in steps
                ]
            )
        low, high = curve_band(metric, mean, ci)
        line = ax.errorbar(
            steps,
            mean,
            yerr=[mean - low, high - mean],
            marker="o",
            markersize=3,
            capsize=2,
            elinewidth=0.8,
            label=f"{variant} ({len(per_seed)} seed{'s' if len(per_seed) > 1 else ''})",
        )
        color = line.lines[0].get_color()
        ax.fill_between(steps, low, high, alpha=0.15, color=color)
        final = (held or {}).get(variant)
        if final is not None:
            value, half, _ = across_seeds(final.per_seed, metric)
            if not math.isnan(value):
                half = 0.0 if math.isnan(half) else half
                f_low, f_high = curve_band(metric, np.array([value]), np.array([half]))
                ax.errorbar(
                    [steps[-1]],
                    [value],
                    yerr=[[value - f_low[0]], [f_high[0] - value]],
                    marker="D",
                    markersize=6,
                    capsize=4,
                    color=color,
                    markeredgecolor="black",
                    linestyle="none",
                    zorder=3,
                    label="_nolegend_" if labelled else _held_label(final, metric),
                )
                labelled = True
        drawn = True
    for k, (name, value) in enumerate((baselines or {}).items()):
        if drawn and not math.isnan(value):
            ax.axhline(value, color=f"C{k + 3}", linestyle="--", linewidth=1, label=name)
    if drawn:
        ax.set_xlabel(X_LABELS.get(x, x))
        ax.set_ylabel(metric.replace("_", " "))
        ax.set_title(title)
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8)
        fig.tight_layout()
        path.parent.mkdir(parents=True, exist_ok=True)
        fig.savefig(path)
    plt.close(fig)
    return drawn


def baseline_values(evals: Evals, metric: str) -> dict[str, float]:
    """Baselines (variants ``baseline-<name>``) of the first evaluation that has them."""
    for per_variant in evals.values():
        found = {
            v.removeprefix("baseline-"): across_seeds(list(seeds.values()), metric)[0]
            for v, seeds in per_variant.items()
            if v.startswith("baseline-")
        }
        if found:
            return found
    return {}


def curves_section(
    run_dir: Path, curves: Curves, metric: str, baselines: dict, held: dict[str, HeldOut]
) -> list[str]:
    """The plots of one metric, against steps and against wall time, with their captions."""
    lines = []
    name = metric.replace("_", " ")
    for x, suffix, against in (
        ("step", "", "training steps"),
        ("wall_seconds", "_time", "wall time"),
    ):
        png = run_dir / "plots" / f"curve_{metric}{suffix}.png"
        if plot_curves(curves, metric, png, f"{name} vs {against}", x, baselines, held):
            lines += [f"![{metric} vs {against}](plots/{png.name})", ""]
    if baselines and lines:
        lines += [
            "Dashed lines: baselines on the evaluation's episodes ("
            + ", ".join(f"{k} {v:.3f}" for k, v in baselines.items())
            + ").",
            "",
        ]
    return lines


def held_out_caption(held: dict[str, HeldOut], metric: str) -> list[str]:
    """What the diamonds and bars of the curves are ([] without held-out evaluations)."""
    marked = {h.name: h.episodes(metric) for h in held.values() if h.episodes(metric)}
    if not marked:
        return []
    evaluations = ", ".join(f"`{n}`, {e:,} episodes a seed" for n, e in marked.items())
    return [
        f"Diamonds: the held-out evaluation of the final policies ({evaluations}) with its "
        "95% interval, at the last training step; bars: each periodic evaluation's 95% "
        "interval.",
        "",
    ]
