"""The report's "Relation sets" section: how big each variant's relational graph is.

Shown when the variants of a run differ in ``policy.relations`` (Fig. 4): per relation
set, the edges of one view's graph (``mjnav.world.graph.edge_counts``) in all, per
relation, at the robot's own node (the MLP abstractor keeps those without scoring them)
and between two other nodes (those it keeps or drops), and Σ_r √|E_r|, the abstraction
loss Σ_r ‖A_r‖_F of the graph with every edge kept. Every named set is listed, so that
a figure on some of them still shows how the others compare.

A variant's relations come from its runs' ``config.json`` (the policies trained here),
else from its abstraction probes (``analysis/probes.json``: the set's name, or, in
probes written before they named it, its relations, matched to a set whose graph they
give on their own), else from the ``config.json`` of the run it reuses (``policies``),
where that run lies beside this one.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from mjnav.experiments.scenario import beside
from mjnav.world.graph import RELATION_SETS, STAR_SETS, edge_counts, resolve_relations

Relations = str | tuple[str, ...]


def _json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text())
    except (OSError, json.JSONDecodeError):
        return None
    return data if isinstance(data, dict) else None


def _from_configs(seeds: list[Path]) -> tuple[Relations, int] | None:
    for seed in seeds:
        config = _json(seed / "config.json")
        policy = (config or {}).get("policy")
        if isinstance(policy, dict) and "relations" in policy:
            relations = policy["relations"]
            view = int(policy.get("view", (config or {}).get("env", {}).get("view", 7)))
            return (relations if isinstance(relations, str) else tuple(relations)), view
    return None


def _named(relations: Any) -> Relations:
    """A relation set's name for probes' relation names, where one gives them on its own."""
    if isinstance(relations, str):
        return relations
    names = tuple(relations)
    for name, members in RELATION_SETS.items():
        if name not in STAR_SETS and members == names:
            return name
    return names


def _from_probes(seeds: list[Path]) -> tuple[Relations, int] | None:
    for seed in seeds:
        probes = _json(seed / "analysis" / "probes.json")
        summary = (probes or {}).get("abstraction")
        if not isinstance(summary, dict):
            continue
        relations = summary.get("relation_set", summary.get("relations"))
        histogram = summary.get("nodes_removed_histogram")
        if relations is None or not isinstance(histogram, list):
            continue
        view = round((len(histogram) - 1) ** 0.5)  # N + 1 bins for N = view² nodes
        return _named(relations), view
    return None


def variant_relations(run_dir: Path, meta: dict[str, Any]) -> dict[str, tuple[Relations, int]]:
    """variant → (relation set name or names, view side) for every variant found."""
    variants = [v for v in meta.get("variants", []) if isinstance(v, str)]
    if not variants:
        variants = sorted(
            p.name for p in run_dir.iterdir() if p.is_dir() and not p.name.startswith("baseline-")
        )
    reused = meta.get("policies") if isinstance(meta.get("policies"), dict) else {}
    out = {}
    for variant in variants:
        seeds = sorted((run_dir / variant).glob("seed_*"))
        found = _from_configs(seeds) or _from_probes(seeds)
        if found is None and isinstance(reused.get(variant), str):
            found = _from_configs(sorted(beside(run_dir, reused[variant]).glob("seed_*")))
        if found is not None:
            out[variant] = found
    return out


def _key(relations: Relations) -> Relations:
    """A set's name, or its names as a tuple (for a list of relations)."""
    return relations if isinstance(relations, str) else resolve_relations(relations)


def _label(relations: Relations) -> str:
    return f"`{relations}`" if isinstance(relations, str) else "list: " + ", ".join(relations)


def relations_section(run_dir: Path, meta: dict[str, Any]) -> list[str]:
    """The section's lines; [] when the variants share one relation set (or none is known)."""
    found = variant_relations(run_dir, meta)
    if len({_key(r) for r, _ in found.values()}) < 2:
        return []
    views = sorted({view for _, view in found.values()})
    lines = [
        "## Relation sets",
        "",
    ]
    for view in views:
        used: dict[Relations, list[str]] = {}
        for variant, (relations, v) in found.items():
            if v == view:
                used.setdefault(_key(relations), []).append(variant)
        sets: list[Relations] = [*RELATION_SETS, *(k for k in used if not isinstance(k, str))]
        counts = {s: edge_counts(view, s) for s in sets}
        lines += [
            f"The graph of one {view}×{view} view ({view * view} nodes) under each relation "
            "set: its edges in all; those at the robot's own node, which the MLP abstractor "
            "keeps without scoring them; those between two other nodes, which it keeps or "
            "drops; and Σ_r √|E_r|, the abstraction loss Σ_r ‖A_r‖_F of the graph with "
            "every edge kept. `remote4_star` is remote4 measured from the robot only: the "
            "remote4 edges with an end at its node. Every edge of it is such an edge, so the "
            "MLP abstractor scores none of them and, as an edge at the robot's node keeps no "
            "node in the graph on its own (`learners/networks/abstractors.py`), removes every "
            "node but the robot's.",
            "",
            "| relation set | variants | relations | edges a view | at the robot's node "
            "| scored by the MLP | Σ_r √\\|E_r\\| |",
            "|---|---|---|---|---|---|---|",
        ]
        for s in sets:
            c = counts[s]
            name = _label(s)
            variants = ", ".join(f"`{v}`" for v in used.get(s, [])) or "–"
            lines.append(
                f"| {name} | {variants} | {len(c.relations)} | {c.total:,} | "
                f"{c.agent_edges:,} | {c.scored_edges:,} | {c.loss_scale:.1f} |"
            )
        names = list(dict.fromkeys(r for s in sets for r in counts[s].relations))
        labels = [_label(s) for s in sets]
        lines += [
            "",
            "Edges a view per relation:",
            "",
            "| relation | " + " | ".join(labels) + " |",
            "|---|" + "---|" * len(sets),
        ]
        for relation in names:
            cells = []
            for s in sets:
                c = counts[s]
                per = dict(zip(c.relations, c.per_relation, strict=True))
                cells.append(f"{per[relation]:,}" if relation in per else "–")
            lines.append(f"| {relation} | " + " | ".join(cells) + " |")
        lines.append("")
    return lines
