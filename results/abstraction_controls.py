"""The answer of paper_abstraction_controls_8m, from its committed eval JSONs.

For every density evaluated: MLP − none per seed in team success and reward with the
MLP's own sampled mask, with every edge kept (``_all``) and with random masks of the
same size (``_random``), and the fraction of the sampled mask's lead over none that the
random mask keeps, (random − none) / (sampled − none), from the per-seed means; then
what each mask kept. Usage::

    python results/abstraction_controls.py [RUN_DIR]  # default: results/paper_abstraction_controls_8m/runs
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

from learners.evaluation.stats import seed_t_test

METRICS = ("team_success", "reward")
MODES = (("sampled", ""), ("all", "_all"), ("random", "_random"))


def load(runs: Path, variant: str, seed: int, name: str) -> dict | None:
    path = runs / variant / f"seed_{seed}" / "eval" / f"{name}.json"
    return json.loads(path.read_text()) if path.exists() else None


def densities(runs: Path) -> list[str]:
    names = {p.stem for p in runs.glob("mlp/seed_*/eval/density_*.json")}
    return sorted({n.split("_")[1] for n in names})


def section(runs: Path, density: str, seeds: list[int]) -> list[str]:
    base = f"density_{density}"
    none = {s: load(runs, "none", s, base) for s in seeds}
    lines = [f"## Density {density}", ""]
    header = "| mask | metric | " + " | ".join(f"seed {s}" for s in seeds) + " | mean |"
    lines += [header, "|" + "---|" * (len(seeds) + 3)]
    leads: dict[tuple[str, str], list[float | None]] = {}
    for mode, suffix in MODES:
        mlp = {s: load(runs, "mlp", s, base + suffix) for s in seeds}
        for metric in METRICS:
            diffs = [
                mlp[s]["metrics"][metric]["mean"] - none[s]["metrics"][metric]["mean"]
                if mlp[s] and none[s]
                else None
                for s in seeds
            ]
            leads[mode, metric] = diffs
            cells = [f"{d:+.3f}" if d is not None else "–" for d in diffs]
            known = [d for d in diffs if d is not None]
            mean = f"{sum(known) / len(known):+.3f}" if known else "–"
            lines.append(f"| MLP {mode} − none | {metric} | " + " | ".join(cells) + f" | {mean} |")
    lines += ["", "Fraction of the sampled mask's lead over none that random masks keep:", ""]
    for metric in METRICS:
        sampled, random = leads["sampled", metric], leads["random", metric]
        pairs = [
            (a, b) for a, b in zip(sampled, random, strict=True) if a is not None and b is not None
        ]
        per_seed = ", ".join(f"{b / a:.2f}" if a else "–" for a, b in pairs)
        if pairs:
            total = sum(b for _, b in pairs) / sum(a for a, _ in pairs)
            lead = seed_t_test([a for a, _ in pairs])
            if lead.interval is not None and not lead.interval.excludes_zero:
                reading = (
                    f"the lead itself, {lead.interval}, is not separable from 0 on these "
                    "seeds, so the fraction says nothing"
                )
            elif total >= 0.8:
                reading = (
                    "at least 80%: by that criterion the lead is regularisation, not relevance"
                )
            else:
                reading = "under 80%: what the mask keeps matters"
            lines.append(
                f"- {metric}: {total:.2f} of the mean lead over {len(pairs)} seeds "
                f"(per seed {per_seed}); {reading}"
            )
            gaps = [b - a for a, b in pairs]  # random − sampled, seed by seed
            test = seed_t_test(gaps)
            if test.interval is not None:
                lines.append(
                    "  - random − sampled mask, per seed "
                    + " / ".join(f"{g:+.3f}" for g in gaps)
                    + f": {test.interval} (95% t interval over the seeds, p {test.p:.3f})"
                )
    lines += ["", "What the masks kept (edges, nodes), per seed:", ""]
    for mode, suffix in MODES:
        kept = []
        for s in seeds:
            data = load(runs, "mlp", s, base + suffix)
            if data and data.get("kept"):
                kept.append(f"{data['kept']['edges_kept']:.2%}, {data['kept']['nodes_kept']:.2%}")
        if kept:
            lines.append(f"- {mode}: " + "; ".join(kept))
    return lines + [""]


def main(argv: list[str]) -> None:
    runs = Path(argv[1] if len(argv) > 1 else "results/paper_abstraction_controls_8m/runs")
    seeds = json.loads((runs / "scenario.json").read_text())["seeds"]
    out = [
        "# What the MLP abstractor's mask does (per seed)",
        "",
        "Made by `python results/abstraction_controls.py` from the eval JSONs of "
        "`runs/` (scenario `paper_abstraction_controls_8m`). Each cell is one seed's MLP "
        "policy minus the no-abstraction policy of the same seed, on the same episodes "
        "(episode means). Masks: `sampled` the MLP's own (as in Figs. 2 and 3), `all` "
        "every node and edge kept, `random` a random mask with the sampled mask's kept "
        "edges per relation and kept nodes, view by view.",
        "",
    ]
    for density in densities(runs):
        out += section(runs, density, seeds)
    planned = json.loads((runs / "scenario.json").read_text())["evals"]
    missing = []
    for name in planned:
        variants = ("mlp",) if name.endswith(("_all", "_random")) else ("mlp", "none")
        lacking = [
            f"{v} seed {s}" for v in variants for s in seeds if load(runs, v, s, name) is None
        ]
        if lacking:
            missing.append(f"{name} ({', '.join(lacking)})")
    if missing:
        out += [
            "Still to run (`mjnav run paper_abstraction_controls_8m` plays them): "
            + "; ".join(missing)
            + ".",
            "",
        ]
    print("\n".join(out))


if __name__ == "__main__":
    main(sys.argv)
