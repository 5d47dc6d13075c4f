"""Replay committed evaluations from the kept runs' weights and compare them with their JSON.

Each evaluation in ``results/<figure>/runs/<variant>/seed_<s>/eval/<name>.json`` is
played again as ``mjnav run`` played it when it was committed: with the full batch
(``learners.evaluation.batch.evaluate_batch``, each episode on its own stream) where its
JSON says ``"schedule": "full_batch"``, else as before the full batch
(``learners.evaluation.batch.evaluate_chunked``: the batched grid evaluation, episode k
on maze seed ``seed + k``, chunks of 256 episodes, the moves sampled from a torch
generator seeded with the training seed, a shuffled channel drawn from
``numpy.random.default_rng([train seed, seed])``), from the policy the figure used
(``policy.pt``, or ``checkpoint.pt`` where a run keeps it). The sampler's draws depend
on which episodes share a chunk, so a replay of the first N episodes is exact only for
N a multiple of 256 or N the whole evaluation.

By default every evaluation of a trained policy is replayed on its first 256 episodes
and compared value by value (the JSON keeps each episode's metrics to 6 decimals);
``--full FIGURE/VARIANT/seed_S/NAME`` (a shell-style pattern, repeatable) replays those
whole and also compares each metric's mean, interval and count; ``--episodes 0`` replays
those alone. ``--match PATTERN`` keeps the evaluations it matches, ``--only intact`` those
with the channel intact. Prints one line per evaluation and exits 1 if any differs::

    nice -n 5 python results/check_policy_files.py \\
        --full 'paper_fig2_abstraction_8m/*/seed_0/density_0.15' \\
        --full paper_fig5_comm_8m/bits_6/seed_0/density_0.15_zero --episodes 0
"""

from __future__ import annotations

import argparse
import fnmatch
import json
import sys
import time
from pathlib import Path

import numpy as np
import torch

from learners.evaluation.batch import evaluate_batch, evaluate_chunked
from learners.evaluation.evaluate import to_json
from learners.training.weight_files import weights_in
from mjnav.experiments.runner import mask_seed
from mjnav.experiments.training import load_trained
from mjnav.world.config import NavConfig

RESULTS = Path(__file__).resolve().parent
FIGURES = (
    "paper_fig2_abstraction_8m",
    "paper_fig3_generalization_8m",
    "paper_fig4_relations_8m",
    "paper_fig5_comm_8m",
)
CHUNK = 256


def policy_dir(figure: str, variant: str, seed: str) -> Path:
    """Where the policy an evaluation played lives: its own run, or the run its
    figure's ``policies`` names (Fig. 3 and Fig. 4's all14 play Fig. 2's)."""
    meta = json.loads((RESULTS / figure / "runs" / "scenario.json").read_text())
    source = meta.get("policies", {}).get(variant)
    if source:
        figure, variant = source.split("/")
    return RESULTS / figure / "runs" / variant / seed


def evaluations(only: str | None) -> list[Path]:
    found = [
        path
        for figure in FIGURES
        for path in sorted((RESULTS / figure / "runs").glob("*/seed_*/eval/*.json"))
        if not path.parts[-4].startswith("baseline-")
    ]
    return [p for p in found if only is None or json.loads(p.read_text())["channel"] == only]


def label(path: Path) -> str:
    """``FIGURE/VARIANT/seed_S/NAME`` of an evaluation's JSON."""
    return "/".join((path.parts[-6], path.parts[-4], path.parts[-3], path.stem))


def replay(path: Path, episodes: int | None) -> tuple[bool, str]:
    """Play the evaluation at ``path`` again (its first ``episodes``, or all of it)."""
    saved = json.loads(path.read_text())
    figure, variant, seed = path.parts[-6], path.parts[-4], path.parts[-3]
    weights = weights_in(policy_dir(figure, variant, seed))
    if weights is None:
        raise SystemExit(f"no weight file for {label(path)} in {policy_dir(figure, variant, seed)}")
    _, models = load_trained(weights)
    n = saved["episodes"] if episodes is None else min(episodes, saved["episodes"])
    train_seed = saved["train_seed"]
    common = {
        "seed": saved["seed"],
        "greedy": saved["greedy"],
        "generator": torch.Generator().manual_seed(train_seed),
        "channel": saved["channel"],
        "rng": np.random.default_rng([train_seed, saved["seed"]]),
    }
    env = NavConfig.from_dict(saved["env"])
    if saved.get("schedule") == "full_batch":  # every episode on its own stream
        mask = saved.get("mask", "sampled")
        generator = torch.Generator().manual_seed(mask_seed(train_seed, saved["seed"]))
        results = evaluate_batch(models, env, n, mask=mask, mask_generator=generator, **common)
    else:  # evaluations made before the full batch: chunks of 256 sharing a sampler
        results = evaluate_chunked(models, env, n, chunk=CHUNK, **common)
    again = to_json(results, {})["metrics"]
    if n == saved["episodes"]:
        same = again == saved["metrics"]
    else:
        same = all(again[m]["values"] == saved["metrics"][m]["values"][:n] for m in again)
    return same, f"{n} of {saved['episodes']} episodes from {weights.relative_to(RESULTS)}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument(
        "--full",
        action="append",
        default=[],
        metavar="FIGURE/VARIANT/SEED/NAME",
        help="replay the evaluations this pattern matches whole (repeatable)",
    )
    parser.add_argument(
        "--match",
        action="append",
        default=[],
        metavar="FIGURE/VARIANT/SEED/NAME",
        help="only the evaluations this pattern matches (repeatable; default all)",
    )
    parser.add_argument(
        "--only",
        choices=("intact", "zero", "shuffle"),
        help="only the evaluations with this channel",
    )
    parser.add_argument(
        "--episodes",
        type=int,
        default=CHUNK,
        help=f"episodes replayed of the others, 0 for none (default {CHUNK})",
    )
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    if args.episodes < 0 or args.episodes % CHUNK:
        parser.error(f"--episodes must be 0 or a multiple of {CHUNK}, got {args.episodes}")
    found = [
        p
        for p in evaluations(args.only)
        if not args.match or any(fnmatch.fnmatchcase(label(p), m) for m in args.match)
    ]
    whole = set()
    for pattern in args.full:
        matched = [p for p in found if fnmatch.fnmatchcase(label(p), pattern)]
        if not matched:
            parser.error(f"--full {pattern!r} matches no evaluation (FIGURE/VARIANT/SEED/NAME)")
        whole.update(matched)
    others = [p for p in found if p not in whole] if args.episodes else []
    paths = others + sorted(whole)
    failed = 0
    for path in paths:
        start = time.perf_counter()
        same, what = replay(path, None if path in whole else args.episodes)
        failed += not same
        seconds = time.perf_counter() - start
        verdict = "same" if same else "DIFFERS"
        print(f"{verdict}  {path.relative_to(RESULTS)}: {what}, {seconds:.0f} s", flush=True)
    print(f"{len(paths) - failed} of {len(paths)} evaluations replayed identically")
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
