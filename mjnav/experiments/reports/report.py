"""The report of a scenario run: ``report.md`` with its tables and plots in the paper's form.

Reads a run directory laid out by ``mjnav run`` (``<variant>/seed_<s>/metrics.csv``
training curves and ``<variant>/seed_<s>/eval/<name>.json`` evaluations) and writes
``report.md`` and ``plots/*.png`` into it: the seeds' status and the claims' verdicts
(``verdicts``), the training curves (``curves``), a table per evaluation and
``bars_<eval>.png``, average reward and timeout per variant for one evaluation (Fig. 3:
density 0.25; Fig. 4: per relation set), the channel and abstraction sections
(``probes``), the relation sets' sizes where the variants differ in them
(``relations``), the sim-to-grid transfer, the realism sweep (``sweep``) and the videos.
A table cell is a mean over seeds with its 95% interval (``tables.across_seeds``).
"""

from __future__ import annotations

import math
import os
import platform
from collections import defaultdict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from learners.evaluation.stats import t_half_width
from mjnav.experiments.budgets import cap_note, run_stops
from mjnav.experiments.reports.curves import (
    Curves,
    baseline_values,
    curves_section,
    held_out,
    held_out_caption,
    pyplot,
    read_curves,
)
from mjnav.experiments.reports.probes import abstraction_section, channel_section, read_probes
from mjnav.experiments.reports.relations import relations_section
from mjnav.experiments.reports.sweep import is_sweep, sweep_section
from mjnav.experiments.reports.tables import Evals, across_seeds, first_meta, fmt
from mjnav.experiments.reports.verdicts import (
    claims_section,
    completeness,
    read_meta,
    read_run_json,
)

TABLE_METRICS = ("reward", "timeout", "team_success", "spl", "episode_length", "collisions")
TRANSFER_METRICS = (
    "team_success",
    "spl",
    "reward",
    "timeout",
    "perception_accuracy",
    "rule_agreement",
)


@dataclass(frozen=True)
class ReportSpec:
    """What a report says beside what its run directory holds."""

    title: str = ""
    """The report's heading (default: the run directory's name)."""
    description: str = ""
    curves: tuple[str, ...] = ("reward", "timeout")
    """Metrics whose training curves are plotted."""
    bars: tuple[str, ...] = ()
    """Evaluations drawn as bar charts."""
    commands: tuple[str, ...] = ()
    """Every distinct command that ran in the directory, first use first
    (``mjnav.experiments.runner.command_history``): the report names the first as the
    command and the others as the ones that resumed or re-evaluated it."""
    meta: dict[str, Any] | None = None
    """The run's ``scenario.json`` (``verdicts.read_meta``); None: read from the run."""

    @classmethod
    def from_meta(cls, meta: dict[str, Any], title: str = "") -> ReportSpec:
        """The report a ``scenario.json`` asks for; ``title`` overrides its name."""
        commands = meta.get("commands") or [meta.get("command", "")]
        return cls(
            title=title or meta.get("name", ""),
            description=meta.get("description", ""),
            curves=tuple(meta.get("curves", ("reward", "timeout"))),
            bars=tuple(meta.get("bars", ())),
            commands=tuple(c for c in commands if c),
            meta=meta,
        )


def read_evals(run_dir: Path) -> Evals:
    """eval name → variant → seed → the JSON of ``learners.evaluation.evaluate.write_json``."""
    evals: Evals = defaultdict(lambda: defaultdict(dict))
    for path in sorted(run_dir.glob("*/seed_*/eval/*.json")):
        variant, seed = path.parts[-4], int(path.parts[-3].removeprefix("seed_"))
        evals[path.stem][variant][seed] = read_run_json(path)
    return {k: dict(v) for k, v in evals.items()}


def plot_bars(per_variant: dict[str, dict[int, dict]], path: Path, title: str) -> None:
    plt = pyplot()
    variants = list(per_variant)
    # Baselines in grey, learnt policies in blue; labels slanted and right-aligned so
    # that long names ("baseline-frontier") do not run into each other.
    colors = ["#999999" if v.startswith("baseline-") else "#4c72b0" for v in variants]
    fig, axes = plt.subplots(1, 2, figsize=(7, 3.6), dpi=100)
    for ax, metric in zip(axes, ("reward", "timeout"), strict=True):
        stats = [across_seeds(list(per_variant[v].values()), metric) for v in variants]
        means = [s[0] for s in stats]
        errs = [0.0 if math.isnan(s[1]) else s[1] for s in stats]
        ax.bar(variants, means, yerr=errs, capsize=4, color=colors)
        ax.set_title(f"{'average reward' if metric == 'reward' else 'timeout'}")
        ax.grid(axis="y", alpha=0.3)
        plt.setp(ax.get_xticklabels(), rotation=35, ha="right", rotation_mode="anchor")
    fig.suptitle(title, fontsize=10)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def _commands(commands: tuple[str, ...]) -> list[str]:
    """The report's command lines: the first command, then any that resumed or re-evaluated it."""
    if not commands:
        return [""]
    lines = [f"- Command: `{commands[0]}`"]
    if len(commands) > 1:
        lines.append("- Resumed or re-evaluated with: " + "; ".join(f"`{c}`" for c in commands[1:]))
    return lines


def write_run_report(run_dir: str | Path, title: str = "") -> Path:
    """Write the report of a run directory from what its ``scenario.json`` says (name,
    description, curves, bars, commands); ``title`` overrides the scenario's name. A
    directory without ``scenario.json`` (``mjnav train``) gets the default curves."""
    return write_report(run_dir, ReportSpec.from_meta(read_meta(Path(run_dir)), title))


def write_report(run_dir: str | Path, spec: ReportSpec) -> Path:
    """Write ``report.md`` and ``plots/`` for a run directory; returns the report's path."""
    run_dir = Path(run_dir)
    curves, evals = read_curves(run_dir), read_evals(run_dir)
    meta = read_meta(run_dir) if spec.meta is None else spec.meta
    seeds_lines, complete = completeness(run_dir, meta)
    probes = read_probes(run_dir)
    title = spec.title or run_dir.name
    lines = [
        *_heading(title, spec),
        *_budget(run_dir),
        *seeds_lines,
        *claims_section(meta, curves, evals, complete),
        *_curves_part(run_dir, curves, evals, spec.curves),
        *_evaluations_part(run_dir, evals, title, spec.bars),
        *relations_section(run_dir, meta),
        *channel_section(evals, probes),
        *abstraction_section(probes, run_dir),
        *transfer_table(evals),
        *sweep_section(evals, run_dir),
        *videos_section(run_dir),
    ]
    path = run_dir / "report.md"
    path.write_text("\n".join(lines).replace("\n\n\n", "\n\n") + "\n")
    return path


def _heading(title: str, spec: ReportSpec) -> list[str]:
    """The title, the description, the commands and the hardware."""
    lines = [f"# {title}", ""]
    if spec.description:
        lines += [spec.description.strip(), ""]
    return lines + [
        *_commands(spec.commands),
        f"- Hardware: {platform.machine()}, {os.cpu_count() or 0} CPU cores, "
        f"{platform.system()} (Python {platform.python_version()})",
        "",
    ]


def _curves_part(
    run_dir: Path, curves: Curves, evals: Evals, metrics: tuple[str, ...]
) -> list[str]:
    """The training curves' plots and the last periodic evaluation of each run."""
    if not curves:
        return []
    held = held_out(run_dir, curves, evals)
    lines = ["## Training curves (periodic evaluations)", ""]
    lines += held_out_caption(held, metrics[0]) if metrics else []
    for metric in metrics:
        lines += curves_section(run_dir, curves, metric, baseline_values(evals, metric), held)
    return lines + _final_table(curves)


def _evaluations_part(run_dir: Path, evals: Evals, title: str, bars: tuple[str, ...]) -> list[str]:
    """A table per evaluation, and its bars where the spec asks for them."""
    lines: list[str] = []
    for name, per_variant in evals.items():
        lines += [f"## Evaluation `{name}`", ""]
        lines += [_eval_meta(first_meta(per_variant)), ""]
        lines += _eval_table(per_variant)
        if name in bars:
            png = run_dir / "plots" / f"bars_{name}.png"
            plot_bars(per_variant, png, f"{title}: {name}")
            lines += ["", f"![{name}](plots/{png.name})"]
        lines.append("")
    return lines


def videos_section(run_dir: Path) -> list[str]:
    """Links to the rollout videos ``mjnav run`` wrote under ``run_dir/videos`` (none: [])."""
    # A .partial.mp4 is a film cut off mid-way.
    videos = [
        v for v in sorted((run_dir / "videos").glob("*.mp4")) if not v.name.endswith(".partial.mp4")
    ]
    if not videos:
        return []
    return ["## Videos", "", *(f"- [{v.name}](videos/{v.name})" for v in videos), ""]


def _budget(run_dir: Path) -> list[str]:
    configs = sorted(run_dir.glob("*/seed_*/config.json"))
    if not configs:
        return []
    data = read_run_json(configs[0])
    train = data.get("a3c") or data.get("train") or {}
    keys = [k for k in ("total_steps", "workers", "envs_per_worker", "t_max", "lr") if k in train]
    budget = ", ".join(f"{k} {train[k]}" for k in keys)
    cap = cap_note(run_stops(run_dir))
    budget += f"; {cap}" if budget and cap else ""
    return [f"- Budget per run: {budget}" if budget else "", ""]


def _final_table(curves: dict) -> list[str]:
    lines = [
        "Last periodic evaluation of each run (mean over seeds ± 95% CI):",
        "",
        "| variant | seeds | steps | reward | timeout | team success | SPL | wall s |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for variant, per_seed in curves.items():
        last = [rows[-1] for rows in per_seed.values()]
        cells = []
        for m in ("reward", "timeout", "team_success", "spl"):
            vals = np.array([r.get(m, math.nan) for r in last])
            vals = vals[~np.isnan(vals)]
            if vals.size == 0:
                cells.append("–")
                continue
            cells.append(fmt(float(vals.mean()), t_half_width(vals)))
        steps = int(np.mean([r["step"] for r in last]))
        wall = np.mean([r.get("wall_seconds", math.nan) for r in last])
        lines.append(
            f"| {variant} | {len(last)} | {steps:,} | " + " | ".join(cells) + f" | {wall:.0f} |"
        )
    return lines + [""]


def _eval_meta(meta: dict[str, Any]) -> str:
    env = meta.get("env", {})
    parts = [f"backend {meta.get('backend', '?')}"]
    if "physics" in meta and meta["physics"]:
        parts.append("physics " + ", ".join(f"{k}={v}" for k, v in meta["physics"].items()))
    parts += [f"{k} {env[k]}" for k in ("size", "density", "max_steps") if k in env]
    parts.append(f"{meta.get('episodes', '?')} episodes per seed")
    if meta.get("channel", "intact") != "intact":
        parts.append(f"received messages {meta['channel']}")
    if meta.get("mask", "sampled") != "sampled":
        parts.append(f"MLP abstractor's mask {meta['mask']}")
    return "Setting: " + "; ".join(str(p) for p in parts) + "."


def _eval_table(per_variant: dict[str, dict[int, dict]]) -> list[str]:
    header = "| variant | seeds | " + " | ".join(m.replace("_", " ") for m in TABLE_METRICS) + " |"
    lines = [header, "|" + "---|" * (len(TABLE_METRICS) + 2)]
    for variant, per_seed in per_variant.items():
        cells = [fmt(*across_seeds(list(per_seed.values()), m)[:2]) for m in TABLE_METRICS]
        lines.append(f"| {variant} | {len(per_seed)} | " + " | ".join(cells) + " |")
    return lines


def transfer_table(evals: dict[str, dict[str, dict[int, dict[str, Any]]]]) -> list[str]:
    """Grid and MuJoCo evaluations of the same policies side by side, with the gap."""
    grid = [n for n, pv in evals.items() if _backend(pv) == "grid"]
    # The realism sweep's levels have their own section (``sweep``).
    physics = [
        n for n, pv in evals.items() if _backend(pv) == "mujoco" and not is_sweep(first_meta(pv))
    ]
    if not grid or not physics:
        return []
    base = grid[0]
    lines = [
        "## Sim-to-grid transfer",
        "",
        f"Each MuJoCo evaluation against `{base}` (grid); gap = MuJoCo − grid. "
        "perception accuracy: segmented tiles equal to the ground truth; rule agreement: "
        "steps whose resulting cells equal the grid rules' for the same cells and moves.",
        "",
    ]
    for variant in evals[base]:
        if not any(variant in evals[p] for p in physics):
            continue  # e.g. a baseline played on the grid evaluation only
        cols = [base, *physics]
        lines += [
            f"Variant `{variant}`:",
            "",
            "| metric | "
            + " | ".join(cols)
            + " | "
            + " | ".join(f"gap {p}" for p in physics)
            + " |",
            "|" + "---|" * (1 + len(cols) + len(physics)),
        ]
        for m in TRANSFER_METRICS:
            stats = [across_seeds(list(evals[c].get(variant, {}).values()), m) for c in cols]
            if all(math.isnan(st[0]) for st in stats[1:]):
                continue
            g = stats[0][0] if not math.isnan(stats[0][0]) else 1.0  # the grid is exact
            gaps = [f"{st[0] - g:+.3f}" for st in stats[1:]]
            cells = [fmt(*st[:2]) if not math.isnan(st[0]) else "1 (exact)" for st in stats]
            lines.append(
                f"| {m.replace('_', ' ')} | " + " | ".join(cells) + " | " + " | ".join(gaps) + " |"
            )
        lines.append("")
    return lines


def _backend(per_variant: dict[str, dict[int, dict[str, Any]]]) -> str:
    return str(first_meta(per_variant).get("backend", ""))
