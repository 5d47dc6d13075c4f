"""The report's channel and abstraction sections.

**The channel's worth.** Every evaluation with ``channel = "zero"`` or ``"shuffle"`` is
set beside the intact evaluation of the same setting (same backend, env and episodes).
The drop, intact − intervened, is one difference of episode means per seed on the
episodes both played, tested over seeds (``learners.evaluation.stats.seed_t_test``).
The team-success drops of the variants with a channel are one family of secondary
checks, their p-values adjusted together by Holm's method
(``learners.evaluation.stats.holm``); the others are shown untested.

**What the symbols carry.** This comes from each seed's ``analysis/probes.json``
(``learners.evaluation.probes``). It gives the mutual information between a sender's
symbol and the goal in its view and the goal's direction, and between a received symbol
and the receiver's next move. The mean over seeds is shown with the permutation nulls'
means (over their 20 permutations; their largest are in ``probes.json`` as ``null_max``
and ``block_null_max``): what the estimator reads on the same samples with nothing to
find, the pairing broken one sample at a time and one episode at a time. Probes written
before the episode null existed show the first only.

**What abstraction keeps.** Also from ``analysis/probes.json``: the fraction of edges
kept per relation, the nodes removed per view, and the nodes kept per tile class. There
is a picture of one view's kept graph (``plots/abstraction_<variant>.png``).
"""

from __future__ import annotations

import contextlib
import json
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from learners.evaluation.stats import seed_t_test
from mjnav.experiments.reports.curves import pyplot
from mjnav.experiments.reports.tables import first_meta
from mjnav.experiments.reports.verdicts import (
    Comparison,
    adjust,
    common_episodes,
    episode_values,
    paired,
    read_run_json,
)
from mjnav.world.config import ConfigError, NavConfig
from mjnav.world.graph import view_adjacency

DROP_METRICS = ("team_success", "reward", "spl")


def read_probes(run_dir: Path) -> dict[str, dict[int, dict[str, Any]]]:
    """variant → seed → ``analysis/probes.json``."""
    out: dict[str, dict[int, dict[str, Any]]] = {}
    for path in sorted(run_dir.glob("*/seed_*/analysis/probes.json")):
        variant, seed = path.parts[-4], int(path.parts[-3].removeprefix("seed_"))
        out.setdefault(variant, {})[seed] = read_run_json(path)
    return out


def _setting(meta: dict[str, Any]) -> tuple:
    """What must match between an intervened evaluation and its intact reference (the
    episode count need not: both start at the same maze seed, and the drop pairs their
    common first episodes). The env is compared as a ``NavConfig``, so that a key added
    since with its default (an evaluation written later) still matches: a new key's
    default must keep the behaviour from before it existed."""
    env = meta.get("env")
    same_env: object = json.dumps(env, sort_keys=True)
    if isinstance(env, dict):
        with contextlib.suppress(ConfigError, TypeError, ValueError):
            same_env = NavConfig.from_dict(env)
    return meta.get("backend"), same_env, meta.get("seed"), meta.get("greedy")


CHANNEL_TEXT = (
    "Received messages replaced at test time: `zero` (all-zero bits), `shuffle` (at every "
    "step, the messages received in another episode, never the episode's own; "
    "learners.evaluation.batch.ChannelIntervention). Each cell: the intervened mean, and "
    "the drop (intact − intervened: one difference of episode means per seed, on the same "
    "mazes) with its 95% t interval over seeds. The team-success drops of the variants "
    "with a channel are tested, their two-sided p-values adjusted together by Holm's "
    "method (secondary checks, not the paper's); a variant without a channel shows the "
    "noise of sampled policies on the same mazes, and the reward and SPL drops are shown "
    "untested (reward is agent success plus team success: the same test)."
)
"""The caption of the table of intervened evaluations ("Is the channel used?")."""

MI_TEXT = (
    "Mutual information in bits (mean over seeds; Miller–Madow corrected; in brackets the "
    "permutation nulls, the mean of what the estimator reads on the same samples over 20 "
    "random breaks of the pairing: `null` one sample at a time, `by episode` one episode at "
    "a time, each episode's symbols beside another episode's samples, which keeps what one "
    "episode's samples share, such as its goal cell; a value is worth something only above "
    "both). Senders and receivers not yet on the goal; a receiver's first step, with the "
    "all-zero start message, is left out. Goal direction: the compass sign of the goal's "
    "offset (9 values). The last two columns: what a robot waiting on the goal could tell, "
    "I(symbol; goal cell) over senders on the goal, and I(received; next move) over the "
    "receivers whose sender is on the goal (mean over the seeds that have such samples; – "
    "where none has)."
)
"""The caption of the mutual information table."""

MI_COLUMNS = (
    "symbols used",
    "symbol entropy",
    "I(symbol; goal in view)",
    "I(symbol; goal direction)",
    "I(received; next move)",
    "I(symbol; goal cell), on the goal",
    "I(received; next move), from the goal",
)
#: Probed by every probes.json.
MI_KEYS = ("mi_symbol_goal_in_view", "mi_symbol_goal_direction", "mi_received_next_move")
#: Absent from probes written before they were measured; ``bits`` None without samples.
MI_LATER_KEYS = ("mi_waiting_symbol_goal_cell", "mi_from_waiting_next_move")


def _table(columns: Sequence[str], rows: list[str]) -> list[str]:
    """A Markdown table of ``rows`` (already ``| … |`` lines) under ``columns``."""
    return ["| " + " | ".join(columns) + " |", "|" + "---|" * len(columns), *rows]


def channel_section(evals: dict, probes: dict) -> list[str]:
    """Intact vs zeroed vs shuffled messages, and the mutual information table."""
    lines: list[str] = []
    drops = _drop_rows(evals)
    if drops:
        columns = ("variant", "messages", "seeds", *(m.replace("_", " ") for m in DROP_METRICS))
        lines += ["## Is the channel used?", "", CHANNEL_TEXT, "", *_table(columns, drops), ""]
    mi = [_mi_row(v, per_seed) for v, per_seed in probes.items()]
    mi = [row for row in mi if row]
    if mi:
        lines += [MI_TEXT, "", *_table(("variant", "seeds", *MI_COLUMNS), mi), ""]
    return lines


def _channel(per_variant: dict) -> str:
    return first_meta(per_variant).get("channel", "intact")


TESTED_DROP = "team_success"
"""The drop tested for the channel's worth: team success (reward is agent success plus
team success, the same test; SPL's drop is shown beside it, untested)."""


def _drop_rows(evals: dict) -> list[str]:
    """One row per variant of each intervened evaluation that has an intact reference.
    The team-success drops of the variants with a channel are one family, adjusted
    together (module docstring); a variant without one (0 bits) shows the noise of
    sampled policies on the same mazes and is not tested."""
    intact = {n: pv for n, pv in evals.items() if _channel(pv) == "intact"}
    found = []
    for name, per_variant in evals.items():
        if _channel(per_variant) == "intact":
            continue
        setting = _setting(first_meta(per_variant))
        base = next((n for n, pv in intact.items() if _setting(first_meta(pv)) == setting), None)
        if base is None:
            continue
        for variant, per_seed in per_variant.items():
            reference = evals[base].get(variant)
            if reference:
                found.append((variant, reference, per_seed, name, base, _channel(per_variant)))
    drops = [_drops(reference, per_seed, variant) for variant, reference, per_seed, *_ in found]
    tested = [
        (r, k)
        for r, ((_, _, per_seed, *_), row) in enumerate(zip(found, drops, strict=True))
        if _has_channel(per_seed)
        for k, m in enumerate(DROP_METRICS)
        if m == TESTED_DROP and row[k][0] is not None
    ]
    adjusted = adjust([drops[r][k][0] for r, k in tested])
    for (r, k), c in zip(tested, adjusted, strict=True):
        drops[r][k] = (c, drops[r][k][1])
    rows = []
    for (variant, _, _, name, base, how), row in zip(found, drops, strict=True):
        cells, seeds = [], 0
        for c, mean in row:
            if c is None or c.test is None:
                cells.append("–")
                continue
            seeds = max(seeds, c.seeds)
            interval = str(c.test.interval) if c.test.interval else "–"
            p = "" if math.isnan(c.p_adjusted) else f", p {c.p_adjusted:.3f}"
            cells.append(f"{mean:.3f} (drop {interval}{p})")
        rows.append(
            f"| {variant} | {how} (`{name}` vs `{base}`) | {seeds} | " + " | ".join(cells) + " |"
        )
    return rows


def _has_channel(per_seed: dict) -> bool:
    """Whether the evaluated policy sends messages (its env has message bits and more
    than one robot)."""
    env = next(iter(per_seed.values())).get("env") or {}
    return env.get("comm_bits", 0) > 0 and env.get("n_agents", 2) > 1


def _drops(reference: dict, per_seed: dict, variant: str) -> list[tuple[Comparison | None, float]]:
    """Per drop metric: the test of intact − intervened over seeds and the intervened
    mean (None and nan where a side has no values)."""
    out: list[tuple[Comparison | None, float]] = []
    for m in DROP_METRICS:
        a, b = paired(variant, episode_values(reference, m), variant, episode_values(per_seed, m))
        if not a:
            out.append((None, math.nan))
            continue
        a, b = common_episodes(a, b)
        mean_b = float(np.mean([x.mean() for x in b]))
        test = seed_t_test([x.mean() - y.mean() for x, y in zip(a, b, strict=True)])
        out.append((Comparison(variant, ">", variant, test), mean_b))
    return out


def _mean(of: list[dict[str, Any]], key: str, sub: str | None = None) -> float:
    """The mean over seeds of a channel probe's ``key`` (its entry ``sub``)."""
    return float(np.mean([c[key][sub] if sub else c[key] for c in of]))


def _mi_cell(of: list[dict[str, Any]], key: str) -> str:
    """Bits over the seeds ``of``, with the nulls in brackets; – where no seed has them."""
    if not of:
        return "–"
    nulls = f"null {_mean(of, key, 'null_mean'):.4f}"
    if all(c[key].get("block_null_mean") is not None for c in of):
        nulls += f", by episode {_mean(of, key, 'block_null_mean'):.4f}"
    return f"{_mean(of, key, 'bits'):.4f} ({nulls})"


def _mi_row(variant: str, per_seed: dict[int, dict[str, Any]]) -> str:
    """A variant's row of the mutual information table ("" without channel probes)."""
    channels = [p["channel"] for p in per_seed.values() if p.get("channel")]
    if not channels:
        return ""
    cells = [f"{_mean(channels, 'symbols_used'):.0f}", f"{_mean(channels, 'symbol_entropy'):.2f}"]
    cells += [_mi_cell(channels, key) for key in MI_KEYS]
    for key in MI_LATER_KEYS:
        cells.append(_mi_cell([c for c in channels if c.get(key, {}).get("bits") is not None], key))
    return f"| {variant} | {len(channels)} | " + " | ".join(cells) + " |"


def abstraction_section(probes: dict, run_dir: Path) -> list[str]:
    """Edges kept per relation, nodes removed, nodes kept per class, one kept graph."""
    per_variant = {
        v: [p["abstraction"] for p in s.values() if p.get("abstraction")] for v, s in probes.items()
    }
    per_variant = {v: a for v, a in per_variant.items() if a}
    if not per_variant:
        return []
    lines = [
        "## What does abstraction keep?",
        "",
        "From the MLP abstractor's sampled keep decisions on the analysis episodes "
        "(mean over seeds). A node is removed when none of its scored edges is kept; "
        "the robot's own node is never removed.",
        "",
    ]
    for variant, runs in per_variant.items():
        relations = runs[0]["relations"]
        kept = {r: float(np.mean([a["edges_kept_fraction"][r] for a in runs])) for r in relations}
        classes = list(runs[0]["nodes_kept_fraction"])
        by_class = {c: _class_mean(runs, "nodes_kept_fraction", c) for c in classes}
        edge_class = {c: _class_mean(runs, "edges_kept_by_class", c) for c in classes}
        removed = float(np.mean([a["nodes_removed_mean"] for a in runs]))
        overall = float(np.mean([a["edges_kept_overall"] for a in runs]))
        views = int(np.sum([a["observations"] for a in runs]))
        nodes = len(runs[0]["nodes_removed_histogram"]) - 1
        lines += [
            f"Variant `{variant}` ({len(runs)} seed{'s' if len(runs) > 1 else ''}, "
            f"{views:,} views): {overall:.1%} of edges kept, {removed:.2f} of {nodes} nodes "
            "removed per view.",
            "",
            "| relation | " + " | ".join(relations) + " |",
            "|---|" + "---|" * len(relations),
            "| edges kept | " + " | ".join(f"{kept[r]:.3f}" for r in relations) + " |",
            "",
            "| tile class | " + " | ".join(classes) + " |",
            "|---|" + "---|" * len(classes),
            "| nodes kept | "
            + " | ".join("–" if math.isnan(by_class[c]) else f"{by_class[c]:.3f}" for c in classes)
            + " |",
            "| edges kept at such a node | "
            + " | ".join(
                "–" if math.isnan(edge_class[c]) else f"{edge_class[c]:.3f}" for c in classes
            )
            + " |",
            "",
        ]
        example = runs[0].get("example")
        if example:
            png = run_dir / "plots" / f"abstraction_{variant}.png"
            graph = runs[0].get("relation_set", relations)
            plot_kept_graph(example, graph, png, f"{variant}: one view's kept graph")
            lines += [
                f"![{variant}: one view's kept graph](plots/{png.name})",
                "",
                "The view: the first of the analysis episodes with the goal in sight "
                "(and a node removed, if any view had one), from the first seed.",
                "",
            ]
    return lines


def _class_mean(runs: list[dict[str, Any]], key: str, tile: str) -> float:
    """The mean over seeds of one tile class's entry of a per-class table (nan if none
    has it; probes.json files written before a table existed lack it)."""
    values = [a.get(key, {}).get(tile) for a in runs]
    values = [v for v in values if v is not None]
    return float(np.mean(values)) if values else math.nan


TILE_COLOURS = ("#f2f2f2", "#555555", "#2ca02c", "#1f77b4", "#d62728")
"""floor, wall, goal, agent, self (``mjnav.world.tiles.Tile`` order)."""


def plot_kept_graph(
    example: dict[str, Any], relations: str | list[str], path: Path, title: str
) -> None:
    """One view: its tiles (removed nodes crossed out) beside a map of the fraction of
    each node's edges the abstractor kept (an edge counted at both its ends, out of the
    edges the view's full graph gives that node under the run's relation set or
    relations)."""
    plt = pyplot()
    from matplotlib.colors import ListedColormap

    classes = np.asarray(example["classes"])
    side = int(round(math.sqrt(classes.size)))
    mask = np.asarray(example["node_mask"]).reshape(side, side)
    edges = np.asarray(example["edges"], dtype=np.int64).reshape(-1, 3)
    full = view_adjacency(side, relations)
    possible = full.sum((0, 2)) + full.sum((0, 1))
    kept = np.bincount(edges[:, 1], minlength=classes.size) + np.bincount(
        edges[:, 2], minlength=classes.size
    )
    fraction = (kept / np.maximum(possible, 1)).reshape(side, side)
    fig, (tiles, share) = plt.subplots(1, 2, figsize=(7.0, 3.6), dpi=100)
    tiles.imshow(
        classes.reshape(side, side),
        cmap=ListedColormap(TILE_COLOURS),
        vmin=0,
        vmax=len(TILE_COLOURS) - 1,
    )
    tiles.set_title("tiles: floor, wall, goal (green),\nother robot (blue), self (red)", fontsize=8)
    image = share.imshow(fraction, cmap="viridis", vmin=0.0, vmax=1.0)
    share.set_title(
        f"edges kept at each node ({len(edges):,} of {int(full.sum()):,} kept)", fontsize=8
    )
    fig.colorbar(image, ax=share, fraction=0.046, pad=0.04)
    for ax in (tiles, share):
        for y, x in zip(*np.nonzero(mask == 0), strict=True):
            ax.plot(x, y, marker="x", color="red", markersize=9, markeredgewidth=2)
        ax.set_xticks([])
        ax.set_yticks([])
    fig.suptitle(title, fontsize=9)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)
