"""``mjnav train``: A3C training of one variant and seed of a scenario (resumable)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjnav.errors import UserError

NAME = "train"
HELP = (
    "Train one variant and seed of a scenario file with A3C; a run directory that holds a "
    "checkpoint resumes from it."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "scenario", help="scenario name (scenarios/NAME.toml) or path to a TOML file"
    )
    parser.add_argument("--variant", help="variant to train (default: the first)")
    parser.add_argument("--seed", type=int, help="training seed (default: the scenario's first)")
    parser.add_argument("--out", help="run directory (default: runs/SCENARIO/VARIANT/seed_SEED)")
    parser.add_argument("--total-steps", type=int, help="override [train] total_steps")
    parser.add_argument("--workers", type=int, help="override [train] workers")
    parser.add_argument(
        "--trainer",
        choices=("local",),
        default=None,
        help="training engine (default: the scenario's, local)",
    )
    parser.add_argument(
        "--backend",
        choices=("grid", "mujoco"),
        help="env backend the workers train on (default: the scenario's, grid)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from mjnav.scenario import load_scenario
    from mjnav.training import train_spec

    scenario = load_scenario(args.scenario)
    variant = scenario.variant(args.variant) if args.variant else scenario.variants[0]
    seed = scenario.header.seeds[0] if args.seed is None else args.seed
    tables = scenario.variant_config(variant)
    for key, value in (("total_steps", args.total_steps), ("workers", args.workers)):
        if value is not None:
            if value < 1:
                raise UserError(f"--{key.replace('_', '-')} must be at least 1, got {value}")
            tables["train"][key] = value
    spec = train_spec(tables, seed=seed, backend=args.backend or scenario.header.backend)
    out = Path(args.out or Path("runs") / scenario.name / variant.name / f"seed_{seed}")
    row = run_training(spec, out, args.quiet)
    print(
        f"trained {scenario.name}/{variant.name} seed {seed} in {out}: step {row['step']:,}, "
        f"team success {row['team_success']:.3f}, SPL {row['spl']:.3f}, "
        f"reward {row['reward']:.3f}, timeout {row['timeout']:.3f}"
    )
    return 0


def run_training(spec, out: Path, quiet: bool) -> dict:
    from learners.a3c import TrainingError, train

    try:
        return train(spec, out, quiet=quiet)
    except TrainingError as exc:
        raise UserError(str(exc).splitlines()[0]) from None
