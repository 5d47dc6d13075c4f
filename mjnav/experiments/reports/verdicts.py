"""The report's verdict on each of the paper's claims, and which seeds are complete.

A claim (``[[claim]]`` of a scenario, ``mjnav.experiments.scenario.ClaimSpec``) is a list
of comparisons ``a > b`` or ``a < b`` of one metric. Its role says what its test is for:
``primary`` (the paper's question, in its primary metric), ``secondary`` (another
metric or check planned with it) or ``exploratory`` (added after the data were seen).

**Each comparison is a test over seeds** (``learners.evaluation.stats.seed_t_test``).
Seed s of one variant is set beside seed s of the other, on the seeds both have. On an
evaluation, each seed gives one difference of episode means on the same mazes (the
episodes both played); on the training curve, one difference of the seeds' mean over
their periodic evaluations (over the evaluation steps every seed of both sides has). A
baseline is one fixed policy played once: each seed is set beside it (its own episodes'
noise is then in no difference's spread). The interval is Student's t over the per-seed
differences (n − 1 degrees of freedom), the p-value is two-sided. The held-out mazes
are one fixed set shared by every seed and variant: the inference is about that set
(``learners.evaluation.stats``).

**Each role is a family** whose p-values are adjusted together by Holm's method
(``learners.evaluation.stats.holm``): within a report, the paper's primary comparisons
are one family, the secondary ones another, the exploratory ones a third.

A comparison is:
- *supported* when its adjusted p is below 0.05 and its difference on the claimed side;
- *contradicted* when its adjusted p is below 0.05 and its difference on the other side;
- *not decidable below N seeds* when it is neither, and N > n seeds would give the t
  test 80% power at the observed difference and spread, at its family's Bonferroni
  level 0.05 / m (the level of Holm's first step, the strictest it can meet), with
  "(observed against the claim)" where the difference lies on the other side: there
  more seeds are expected to contradict it;
- *not decided* when it is neither and no seed count up to ``MAX_SEEDS`` would decide
  it at the observed difference (or the per-seed differences do not vary at all).

The seeds needed are post-hoc: from 3 seeds the spread is uncertain by a factor of
several, and N scales with its square, so each row also gives the N that the ends of
the spread's 80% interval imply (``learners.evaluation.stats.spread_limits``).

The claim is:
- **mixed** when one comparison is supported and another contradicted;
- **contradicted** when a comparison is contradicted and none supported;
- **supported** when every comparison is;
- **not decided** when a comparison is not decided or has no data (the claim needs
  every comparison);
- **not decidable below N seeds** otherwise, N the most seeds any comparison needs,
  "(observed against the claim)" when one of them lies on the other side.

Each row gives the per-seed differences, the interval, the adjusted p-value and the
minimum detectable effect at 80% power (``stats.minimum_detectable_effect``) for its
seeds at its family's Bonferroni level. A verdict drawn before every planned seed is
complete says so ("provisional").
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, replace
from functools import cached_property
from pathlib import Path
from typing import Any, TypeVar

import numpy as np

from learners.evaluation.stats import (
    ALPHA,
    SeedTest,
    holm,
    minimum_detectable_effect,
    seed_t_test,
    seeds_needed,
    spread_limits,
)
from mjnav.experiments.scenario import CLAIM_ROLES, ClaimSpec, beside

T = TypeVar("T")

MAX_SEEDS = 50
"""The most seeds a power analysis looks for: a comparison that needs more at its
observed difference is *not decided* rather than *not decidable below N seeds*."""


@dataclass(frozen=True)
class Comparison:
    a: str
    op: str
    b: str
    test: SeedTest | None
    """The t test of the per-seed a − b; None when a side has no data."""
    p_adjusted: float = math.nan
    """Holm's adjusted p-value within the family (nan: not adjusted or no test)."""
    family_size: int = 1
    """Comparisons tested in the family (m of Holm's adjustment)."""

    @property
    def seeds(self) -> int:
        return 0 if self.test is None else self.test.seeds

    @property
    def level(self) -> float:
        """The Bonferroni level of the family, at which power is computed."""
        return ALPHA / max(1, self.family_size)

    @property
    def detectable(self) -> float:
        """The minimum detectable effect at 80% power for these seeds (nan below 2)."""
        if self.test is None:
            return math.nan
        return minimum_detectable_effect(self.test.sd, self.seeds, self.level)

    @cached_property
    def needed(self) -> int | None:
        """Seeds that give 80% power at the observed difference and spread (None: none
        up to ``MAX_SEEDS``, or no test)."""
        if self.test is None or self.seeds < 2:
            return None
        return seeds_needed(abs(self.test.estimate), self.test.sd, self.level, most=MAX_SEEDS)

    @property
    def needed_range(self) -> tuple[int | None, int | None]:
        """The seeds needed at the two ends of the spread's 80% interval (None: more
        than ``MAX_SEEDS``, or no test)."""
        if self.test is None or self.seeds < 2:
            return None, None
        effect = abs(self.test.estimate)
        low, high = spread_limits(self.test.sd, self.seeds)
        return (
            seeds_needed(effect, low, self.level, most=MAX_SEEDS),
            seeds_needed(effect, high, self.level, most=MAX_SEEDS),
        )

    @property
    def against(self) -> bool:
        """Whether the observed difference lies on the other side of the claim."""
        return self.test is not None and (self.test.estimate > 0) != (self.op == ">")

    @property
    def status(self) -> str:
        """The comparison's verdict word (module docstring). Before ``adjust`` it reads
        the unadjusted p-value, a family of one."""
        t = self.test
        if t is None:
            return "no data"
        if self.decided:
            return "contradicted" if self.against else "supported"
        below = self.decidable_below
        if below is None:
            return "not decided"
        return f"not decidable below {below} seeds" + AGAINST * (self.against and t.seeds > 1)

    @property
    def decided(self) -> bool:
        """Whether the p-value (adjusted, once ``adjust`` has run) is below ``ALPHA``."""
        if self.test is None or self.test.seeds < 2:
            return False
        p = self.test.p if math.isnan(self.p_adjusted) else self.p_adjusted
        return p < ALPHA

    @property
    def decidable_below(self) -> int | None:
        """For a comparison with a test that is not decided: the seeds that would decide
        it (2 below 2 seeds; ``needed`` where that is more than it has), else None."""
        t = self.test
        if t is None or self.decided:
            return None
        if t.seeds < 2:
            return 2
        needed = self.needed
        if math.isnan(t.p) or needed is None or needed <= t.seeds:
            return None
        return needed


AGAINST = " (observed against the claim)"


def claim_verdict(comparisons: list[Comparison]) -> str:
    """The claim's verdict from its comparisons' statuses (module docstring)."""
    statuses = [c.status for c in comparisons]
    if "supported" in statuses and "contradicted" in statuses:
        return "mixed"
    if "contradicted" in statuses:
        return "contradicted"
    if statuses and all(s == "supported" for s in statuses):
        return "supported"
    if not statuses or any(s in ("not decided", "no data") for s in statuses):
        return "not decided"
    most = max(c.decidable_below or 0 for c in comparisons)
    return f"not decidable below {most} seeds" + AGAINST * any(c.against for c in comparisons)


def episode_values(per_seed: dict[int, dict[str, Any]], metric: str) -> dict[int, np.ndarray]:
    """Seed → the per-episode values of ``metric`` in an evaluation (seeds with data)."""
    out = {}
    for seed in sorted(per_seed):
        values = per_seed[seed]["metrics"].get(metric, {}).get("values")
        if values:
            out[seed] = np.asarray(values, dtype=np.float64)
    return out


def curve_means(
    per_seed: dict[int, list[dict[str, float]]], metric: str, steps: set[float] | None = None
) -> dict[int, float]:
    """Seed → the mean of ``metric`` over its periodic evaluations (those at ``steps``
    only, when given), for the seeds with data."""
    out = {}
    for seed in sorted(per_seed):
        values = [
            r.get(metric, math.nan)
            for r in per_seed[seed]
            if steps is None or r.get("step") in steps
        ]
        values = [v for v in values if not math.isnan(v)]
        if values:
            out[seed] = float(np.mean(values))
    return out


def paired(a: str, xa: dict[int, T], b: str, xb: dict[int, T]) -> tuple[list[T], list[T]]:
    """Both sides' values on the seeds both have, in seed order, seed s beside seed s. A
    baseline is one fixed policy (played once, as seed 0): it stands beside every seed of
    the other side."""
    if _is_reference(a, xa) and not _is_reference(b, xb):
        xa = dict.fromkeys(xb, next(iter(xa.values())))
    elif _is_reference(b, xb) and not _is_reference(a, xa):
        xb = dict.fromkeys(xa, next(iter(xb.values())))
    seeds = sorted(set(xa) & set(xb))
    return [xa[s] for s in seeds], [xb[s] for s in seeds]


def _is_reference(name: str, values: dict) -> bool:
    return name.startswith("baseline-") and len(values) == 1


def common_steps(*runs: dict[int, list[dict[str, float]]]) -> set[float]:
    """The evaluation steps every seed of every run has: a run still training is compared
    over the stretch both have covered."""
    sets = [{r.get("step") for r in rows} for per_seed in runs for rows in per_seed.values()]
    return set.intersection(*sets) if sets else set()


def decide(claim: dict[str, Any], curves: dict, evals: dict) -> list[Comparison]:
    """Every comparison of one claim (a ``ClaimSpec`` as a dict, from scenario.json),
    each with its own t test; not adjusted for the others (``decide_all``)."""
    metric, source = claim.get("metric", "reward"), claim.get("eval", "")
    out = []
    for a, op, b in _spec(claim).comparisons():
        if source:
            per_variant = evals.get(source, {})
            ea, eb = paired(
                a,
                episode_values(per_variant.get(a, {}), metric),
                b,
                episode_values(per_variant.get(b, {}), metric),
            )
            differences = [
                x.mean() - y.mean() for x, y in zip(*common_episodes(ea, eb), strict=True)
            ]
        else:
            ca, cb = curves.get(a, {}), curves.get(b, {})
            steps = common_steps(ca, cb)
            xa, xb = paired(a, curve_means(ca, metric, steps), b, curve_means(cb, metric, steps))
            differences = [x - y for x, y in zip(xa, xb, strict=True)]
        test = seed_t_test(differences) if differences else None
        out.append(Comparison(a, op, b, test))
    return out


def _spec(claim: dict[str, Any]) -> ClaimSpec:
    known = ClaimSpec.__dataclass_fields__
    return ClaimSpec(**{k: v for k, v in claim.items() if k in known})


def adjust(comparisons: list[Comparison]) -> list[Comparison]:
    """The comparisons of one family with Holm's adjusted p-values and the family's size."""
    p = [c.test.p if c.test is not None and c.test.seeds > 1 else math.nan for c in comparisons]
    adjusted = holm(p)
    m = int(np.sum(~np.isnan(np.asarray(p, dtype=float))))
    return [
        replace(c, p_adjusted=float(q), family_size=max(1, m))
        for c, q in zip(comparisons, adjusted, strict=True)
    ]


def decide_all(
    claims: list[dict[str, Any]], curves: dict, evals: dict
) -> list[tuple[dict[str, Any], list[Comparison]]]:
    """Every claim with its comparisons, each family (role) adjusted by Holm's method."""
    decided = [(c, decide(c, curves, evals)) for c in claims]
    out = [(c, list(cs)) for c, cs in decided]
    for family in CLAIM_ROLES:
        members = [
            (i, k)
            for i, (claim, comparisons) in enumerate(decided)
            if _spec(claim).family == family
            for k in range(len(comparisons))
        ]
        adjusted = adjust([decided[i][1][k] for i, k in members])
        for (i, k), c in zip(members, adjusted, strict=True):
            out[i][1][k] = c
    return out


FAMILY_HEADINGS: dict[str, tuple[list[str], str]] = {
    "primary": ([], "The claims, in the paper's words:"),
    "secondary": (
        [
            "### Secondary comparisons",
            "",
            "Other metrics and checks planned with the claims; a family of their own.",
            "",
        ],
        "What each compares:",
    ),
    "exploratory": (
        [
            "### Exploratory comparisons (not claims of the paper)",
            "",
            "Added after the data were seen; a family of their own. The paper makes none of them.",
            "",
        ],
        "What each compares:",
    ),
}


def claims_section(meta: dict[str, Any], curves: dict, evals: dict, complete: int) -> list[str]:
    """The "Claims" section: one table row per comparison and a verdict per claim, a
    table per family (role).

    ``complete``: seeds complete for every variant (a verdict on fewer than planned is
    provisional).
    """
    claims = meta.get("claims") or []
    if not claims:
        return []
    planned = len(meta.get("seeds_planned") or meta.get("seeds") or [])
    lines = [
        "## Claims",
        "",
        "Each comparison is tested over seeds: one difference a − b per seed (seed s beside "
        "seed s; on an evaluation, the difference of episode means on the same mazes; on a "
        "training curve, of each seed's mean over its periodic evaluations), their mean "
        "with its 95% t interval (n − 1 degrees of freedom) and the two-sided p-value "
        "adjusted by Holm's method within the family (the paper's claims; secondary; "
        "exploratory). A comparison is supported or contradicted at adjusted p < 0.05 on "
        "the claimed or the other side; otherwise the seeds it would need for 80% power "
        "at its observed difference and spread (at the family's level 0.05 / m) say whether "
        "more seeds can decide it, and in brackets the seeds at the ends of the spread's "
        '80% interval: a post-hoc figure, uncertain with so few seeds. "Observed against '
        'the claim": more seeds are expected to contradict it. MDE: the smallest '
        "difference its seeds detect with 80% power at the family's level 0.05 / m. A "
        "claim is supported when every comparison is, contradicted when one is and none "
        "supported, mixed when both occur, not decided when a comparison no count of "
        "seeds up to 50 decides is among them (mjnav.experiments.reports.verdicts).",
        "",
    ]
    if complete < planned:
        lines += [
            f"**Provisional:** {complete} of {planned} planned seeds are complete for "
            "every variant.",
            "",
        ]
    decided = decide_all(claims, curves, evals)
    for family in CLAIM_ROLES:
        group = [(c, cs) for c, cs in decided if _spec(c).family == family]
        if not group:
            continue
        heading, words = FAMILY_HEADINGS[family]
        if family == "primary" and not all(c.get("paper", True) for c, _ in group):
            words = "What each claims:"
        lines += heading + _claims_table(group)
        texts = [f"- **{c['name']}**: {c['text']}" for c, _ in group if c.get("text")]
        if texts:
            lines += [words, "", *texts, ""]
    return lines


def _p(value: float) -> str:
    if math.isnan(value):
        return "–"
    return "< 0.001" if value < 0.001 else f"{value:.3f}"


def _needed(c: Comparison) -> str:
    """The seeds for 80% power at the observed difference, with the range the spread's
    80% interval implies: "N (lo–hi)", "> MAX_SEEDS" for more, or –."""
    if c.test is None or c.seeds < 2:
        return "–"

    def count(n: int | None) -> str:
        return str(n) if n is not None else f"> {MAX_SEEDS}"

    low, high = c.needed_range
    return f"{count(c.needed)} ({count(low)}–{count(high)})"


def _claims_table(group: list[tuple[dict[str, Any], list[Comparison]]]) -> list[str]:
    lines = [
        "| claim | on | comparison | seeds | per seed (a − b) | a − b [95% CI] | p (Holm) "
        "| MDE (80%) | seeds for 80% power | comparison | verdict |",
        "|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for claim, comparisons in group:
        verdict = claim_verdict(comparisons)
        on = f"{claim.get('metric', 'reward')}, " + (
            f"eval `{claim['eval']}`" if claim.get("eval") else "training curve"
        )
        for k, c in enumerate(comparisons):
            t = c.test
            cells = [
                f"**{claim['name']}**" if k == 0 else "",
                on if k == 0 else "",
                f"{c.a} {c.op} {c.b}",
                str(c.seeds),
                " / ".join(f"{v:+.3f}" for v in t.values) if t else "–",
                str(t.interval) if t and t.interval else "–",
                _p(c.p_adjusted),
                "–" if math.isnan(c.detectable) else f"{c.detectable:.3f}",
                _needed(c),
                c.status,
                f"**{verdict}**" if k == 0 else "",
            ]
            lines.append("| " + " | ".join(cells) + " |")
    lines.append("")
    return lines


def common_episodes(a: list[np.ndarray], b: list[np.ndarray]) -> tuple[list, list]:
    """Each seed's pair (``paired``: the same seed on both sides) cut to the episodes both
    sides played (the first ones: every evaluation of a setting starts at the same maze)."""
    n = [min(x.size, y.size) for x, y in zip(a, b, strict=True)]
    return [x[:k] for x, k in zip(a, n, strict=True)], [y[:k] for y, k in zip(b, n, strict=True)]


def seed_status(directory: Path, total_steps: int | None) -> str:
    """``done``, ``training (step s of S)`` or ``not started`` for one seed's directory."""
    if (directory / "train_done.json").exists():
        return "done"
    if (directory / "checkpoint.pt").exists():
        step = _last_step(directory / "metrics.csv")
        of = f" of {total_steps:,}" if total_steps else ""
        return f"training (step {step:,}{of})" if step is not None else "training"
    return "not started"


def _last_step(path: Path) -> int | None:
    if not path.exists():
        return None
    lines = [line for line in path.read_text().splitlines() if line.strip()]
    if len(lines) < 2:
        return None
    header = lines[0].split(",")
    if "step" not in header:
        return None
    try:
        return int(float(lines[-1].split(",")[header.index("step")]))
    except (ValueError, IndexError):
        return None


def completeness(run_dir: Path, meta: dict[str, Any]) -> tuple[list[str], int]:
    """The "Seeds" section (what is trained and evaluated, per variant and seed) and the
    number of seeds complete, in order, for every variant."""
    variants = meta.get("variants") or []
    seeds = meta.get("seeds_planned") or meta.get("seeds") or []
    if not variants or not seeds:
        return [], 0
    reused = meta.get("policies") or {}
    if meta.get("train_from") and not reused:  # scenario.json of an older run
        reused = {v: f"{meta['train_from']}/{v}" for v in variants}

    def trained(v: str) -> Path:
        return beside(run_dir, reused[v]) if v in reused else run_dir / v

    evals = meta.get("evals") or []
    steps = meta.get("total_steps") or {}
    lines = [
        "## Seeds",
        "",
        f"Planned: seeds {', '.join(map(str, seeds))} of every variant"
        + (f"; policies trained in `{meta['train_from']}`" if meta.get("train_from") else "")
        + "".join(f"; `{v}` is `{src}`" for v, src in reused.items() if not meta.get("train_from"))
        + ". A seed is complete when it is trained and every evaluation is written.",
        "",
        "| variant | " + " | ".join(f"seed {s}" for s in seeds) + " |",
        "|---|" + "---|" * len(seeds),
    ]
    complete_upto = len(seeds)
    for v in variants:
        cells = []
        for k, s in enumerate(seeds):
            status = seed_status(trained(v) / f"seed_{s}", steps.get(v))
            done = [e for e in evals if (run_dir / v / f"seed_{s}" / "eval" / f"{e}.json").exists()]
            if status == "done":
                status = (
                    "complete"
                    if len(done) == len(evals)
                    else (f"trained, {len(done)} of {len(evals)} evaluations")
                )
            if status != "complete":
                complete_upto = min(complete_upto, k)
            cells.append(status)
        lines.append(f"| {v} | " + " | ".join(cells) + " |")
    return lines + [""], complete_upto


class RunFileError(ValueError):
    """A file of a run directory cannot be read or is malformed: ``scenario.json``
    (``read_meta``), a ``metrics.csv`` (``curves.read_curves``) or a JSON file the report
    reads (``read_run_json``). The message names the file."""


def read_run_json(path: Path) -> Any:
    """A run directory's JSON file (scenario.json, config.json, an evaluation, probes); a
    ``RunFileError`` naming it where it cannot be read (e.g. it is a directory) or is not
    UTF-8 JSON."""
    try:
        return json.loads(path.read_text())
    except OSError as err:
        raise RunFileError(f"{str(path)!r} cannot be read: {err.strerror or err}") from err
    except ValueError as err:  # JSONDecodeError and UnicodeDecodeError are ValueErrors
        raise RunFileError(f"{str(path)!r} is not UTF-8 JSON: {err}") from err


def read_meta(run_dir: Path) -> dict[str, Any]:
    """A run directory's ``scenario.json`` (``{}`` where there is none); a
    ``RunFileError`` where it cannot be read (e.g. it is a directory), is not UTF-8, not
    JSON or not a JSON object."""
    path = run_dir / "scenario.json"
    if not path.exists():
        return {}
    meta = read_run_json(path)
    if not isinstance(meta, dict):
        raise RunFileError(f"{str(path)!r} holds {meta!r}, not a JSON object")
    return meta
