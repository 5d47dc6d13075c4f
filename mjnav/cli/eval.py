"""``mjnav eval``: evaluate a trained run or a baseline on either backend, any maze.

A trained run plays its episodes as a scenario's evaluations do
(``mjnav.experiments.runner.evaluate_trained``): on the grid all at once, so the same
episodes give the same numbers as the run's own ``eval/*.json``. ``--run`` also takes a
folder of runs (a scenario's or a variant's: ``runs/quickstart``), and evaluates each.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from tqdm import tqdm

import mjnav
from learners.evaluation.baselines import BASELINES
from learners.networks.random_masks import MASK_MODES
from learners.training.weight_files import WEIGHT_FILES, is_run
from mjnav.cli.env_options import (
    add_backend_argument,
    add_env_arguments,
    add_physics_arguments,
    check_trained_spaces,
    env_overrides,
    physics_overrides,
)
from mjnav.world.errors import UserError

NAME = "eval"
HELP = (
    "Evaluate a trained run (--run DIR, or a folder of runs) or a baseline (--policy NAME) "
    "over seeded episodes on the grid or MuJoCo backend; prints mean ± 95% CI; "
    "--json PATH writes them."
)
#: Metrics of the one-line-per-run table of a folder of runs.
TABLE = ("team_success", "spl", "timeout", "reward")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    who = parser.add_mutually_exclusive_group(required=True)
    who.add_argument(
        "--run",
        metavar="DIR",
        help="a training run directory (its checkpoint.pt or policy.pt), or a folder of "
        "runs (a scenario's or a variant's) to evaluate each",
    )
    who.add_argument("--policy", choices=tuple(BASELINES), help="a baseline policy")
    add_backend_argument(parser, "grid")
    add_env_arguments(parser, ("size", "density", "max_steps", "n_agents"), untrained={})
    add_physics_arguments(parser)
    parser.add_argument("--episodes", type=int, default=100, help="episodes (default: 100)")
    parser.add_argument(
        "--seed", type=int, default=10_000, help="episode k uses seed+k (default: 10000)"
    )
    parser.add_argument(
        "--greedy",
        action="store_true",
        help="most likely moves, messages and abstractions, not sampled",
    )
    parser.add_argument(
        "--mask",
        choices=MASK_MODES,
        default="sampled",
        help="a trained MLP abstractor's mask: its own (sampled, the default), every node "
        "and edge kept (all), or random of the sampled one's size, view by view (random); "
        "grid only",
    )
    parser.add_argument("--json", metavar="PATH", help="write the metrics as JSON")


def find_runs(directory: str | Path) -> list[Path]:
    """``directory`` if it is a training run (or a weight file), else the runs below it,
    sorted."""
    directory = Path(directory)
    if directory.is_file() or is_run(directory):  # a weight file, or a run's directory
        return [directory]
    if not directory.is_dir():
        raise UserError(f"--run {str(directory)!r}: no such directory")
    found = {p.parent for name in WEIGHT_FILES for p in directory.rglob(name)}
    runs = sorted(found, key=lambda p: p.parts)
    if not runs:
        raise UserError(
            f"--run {str(directory)!r} holds no trained run (no {' or '.join(WEIGHT_FILES)} "
            "in it or below); train first (mjnav train or mjnav run)"
        )
    return runs


def build_env(args: argparse.Namespace, run_dir: Path | None = None) -> Any:
    """The env an evaluation runs in: the trained config with the command-line overrides."""
    from mjnav.world.config import NavConfig, as_dict

    base: dict[str, Any] = {}
    if run_dir is not None:
        from mjnav.experiments.training import load_trained

        base = as_dict(load_trained(run_dir)[0].env)
    config = NavConfig.from_dict({**base, **env_overrides(args)})
    return mjnav.parallel_env(args.backend, config=config, **physics_overrides(args))


def run(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise UserError(f"--episodes must be at least 1, got {args.episodes}")
    if args.mask != "sampled" and (args.policy or args.backend != "grid"):
        raise UserError(
            f"--mask {args.mask} needs a trained run (--run) evaluated on --backend grid"
        )
    check_trained_spaces(args)
    if not args.run:
        return report(args, args.policy, *evaluate_baseline(args))
    runs = find_runs(args.run)
    if len(runs) == 1:
        return report(args, str(runs[0]), *evaluate_run(args, runs[0]))
    print(f"{args.run} holds {len(runs)} trained runs; evaluating each")
    table: dict[str, Any] = {}
    for run_dir in runs:
        results, cfg, elapsed, kept = evaluate_run(args, run_dir)
        row = "  ".join(f"{m} {results[m]}" for m in TABLE if m in results)
        print(f"  {run_dir}  {row}  ({elapsed:.1f} s)")
        table[str(run_dir)] = (results, cfg, elapsed, kept)
    if args.json:
        from learners.evaluation.evaluate import to_json, write_text_atomic

        data = {
            "runs": {
                name: to_json(r, meta(args, name, c, e, k)) for name, (r, c, e, k) in table.items()
            }
        }
        Path(args.json).parent.mkdir(parents=True, exist_ok=True)
        write_text_atomic(Path(args.json), json.dumps(data, indent=2) + "\n")
        print(f"wrote {args.json}")
    return 0


def evaluate_run(
    args: argparse.Namespace, run_dir: Path
) -> tuple[dict[str, Any], Any, float, dict[str, Any] | None]:
    """(estimates, env config, seconds, what the abstractor's masks kept) of the trained
    run ``run_dir`` (``learners.networks.random_masks.KeepRates``; None without a graph
    encoder or off the batched grid)."""
    from learners.networks.random_masks import KeepRates
    from mjnav.experiments.runner import evaluate_trained
    from mjnav.experiments.scenario import EvalSpec
    from mjnav.experiments.training import load_trained
    from mjnav.world.config import NavConfig, as_dict

    trained, _ = load_trained(run_dir)
    config = NavConfig.from_dict({**as_dict(trained.env), **env_overrides(args)})
    spec = EvalSpec(
        name="eval",
        backend=args.backend,
        episodes=args.episodes,
        seed=args.seed,
        greedy=args.greedy,
        physics=physics_overrides(args),
        mask=args.mask,
    )
    if args.mask != "sampled" and trained.policy.abstractor != "mlp":
        raise UserError(
            f"--mask {args.mask} needs a policy with an MLP abstractor; {str(run_dir)!r} has "
            f"abstractor={trained.policy.abstractor!r}"
        )
    start = time.perf_counter()
    rates = KeepRates()
    results = evaluate_trained(
        run_dir,
        config,
        args.episodes,
        spec,
        trained.a3c.seed,
        progress=progress_bar(args),
        keep_rates=rates,
    )
    return results, config, time.perf_counter() - start, rates.summary()


def evaluate_baseline(args: argparse.Namespace) -> tuple[dict[str, Any], Any, float, None]:
    """(estimates, env config, seconds, None) of the baseline ``args.policy``."""
    from learners.evaluation.evaluate import evaluate
    from learners.evaluation.transfer import TransferObserver
    from mjnav.experiments.training import make_agent

    env = build_env(args)
    try:
        agent = make_agent(env, baseline=args.policy, seed=args.seed)
        observer = TransferObserver if args.backend == "mujoco" else None
        start = time.perf_counter()
        results = evaluate(
            env,
            agent,
            args.episodes,
            seed=args.seed,
            progress=progress_bar(args),
            observer=observer,
        )
        return results, env.config, time.perf_counter() - start, None
    finally:
        env.close()


def progress_bar(args: argparse.Namespace) -> Any:
    return lambda it: tqdm(it, total=args.episodes, desc="eval", unit="ep", leave=False)


def meta(
    args: argparse.Namespace, who: str, cfg: Any, elapsed: float, kept: dict[str, Any] | None
) -> dict[str, Any]:
    from mjnav.world.config import as_dict

    return {
        "policy": who,
        "backend": args.backend,
        "episodes": args.episodes,
        "seed": args.seed,
        "greedy": args.greedy,
        "mask": args.mask,
        "kept": kept,
        "env": as_dict(cfg),
        "physics": physics_overrides(args),
        "wall_seconds": round(elapsed, 3),
    }


def report(
    args: argparse.Namespace,
    who: str,
    results: dict[str, Any],
    cfg: Any,
    elapsed: float,
    kept: dict[str, Any] | None,
) -> int:
    from learners.evaluation.evaluate import write_json

    physics = physics_overrides(args)
    how = physics.get("perception", "camera") if args.backend == "mujoco" else "grid rules"
    print(
        f"{who} on {args.backend} ({how}), {cfg.size[0]}×{cfg.size[1]}, density {cfg.density}, "
        f"{args.episodes} episodes (seeds {args.seed}..{args.seed + args.episodes - 1}), "
        f"{elapsed:.1f} s"
    )
    for key, value in results.items():
        print(f"  {key:<20} {value}")
    if kept is not None:
        print(
            f"  mask {args.mask}: {kept['edges_kept']:.2%} of the edges kept, "
            f"{kept['nodes_kept']:.2%} of the nodes"
        )
    if args.json:
        write_json(args.json, results, meta(args, who, cfg, elapsed, kept))
        print(f"wrote {args.json}")
    return 0
