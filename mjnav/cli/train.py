"""``mjnav train``: A3C training of one variant and seed of a scenario (resumable)."""

from __future__ import annotations

import argparse
from pathlib import Path

from mjnav.cli.arguments import add_scenario_arguments
from mjnav.envs.registry import BACKENDS
from mjnav.experiments.training import TRAINERS
from mjnav.experiments.training import trainer as trainer_function
from mjnav.world.errors import UserError

NAME = "train"
HELP = (
    "Train one variant and seed of a scenario file with A3C (or PPO: --set "
    "train.algorithm=ppo); a run directory that holds a checkpoint resumes from it; Ctrl-C "
    "or SIGTERM checkpoints before exiting."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_scenario_arguments(parser)
    parser.add_argument("--variant", help="variant to train (default: the first)")
    parser.add_argument("--seed", type=int, help="training seed (default: the scenario's first)")
    parser.add_argument("--out", help="run directory (default: runs/SCENARIO/VARIANT/seed_SEED)")
    parser.add_argument("--total-steps", type=int, help="override [train] total_steps")
    parser.add_argument(
        "--minutes",
        type=float,
        help="wall-clock budget in minutes, resumed runs included (override [train] minutes); "
        "training stops at whichever of this and --total-steps comes first",
    )
    parser.add_argument("--workers", type=int, help="override [train] workers")
    parser.add_argument(
        "--trainer",
        choices=tuple(TRAINERS),
        default=None,
        help="training engine (default: the scenario's, local); ray needs the [ray] extra",
    )
    parser.add_argument(
        "--address",
        help="Ray cluster to join (auto, HOST:6379, ray://HOST:10001; default: RAY_ADDRESS "
        "or a Ray instance on this machine); --trainer ray only",
    )
    parser.add_argument(
        "--ray-num-cpus-per-worker", type=float, help="CPUs each Ray rollout actor reserves (1)"
    )
    parser.add_argument(
        "--ray-num-gpus-per-worker",
        type=float,
        help="GPUs each Ray rollout actor reserves, for EGL rendering (0)",
    )
    parser.add_argument(
        "--backend",
        choices=tuple(BACKENDS),
        help="env backend the workers train on (default: the scenario's, grid)",
    )
    parser.add_argument("--quiet", action="store_true", help="no progress bar")


def run(args: argparse.Namespace) -> int:
    from mjnav.experiments.scenario import load_scenario
    from mjnav.experiments.training import train_spec

    scenario = load_scenario(args.scenario, overrides=args.set)
    variant = scenario.variant(args.variant) if args.variant else scenario.variants[0]
    seed = scenario.header.seeds[0] if args.seed is None else args.seed
    tables = scenario.variant_config(variant)
    for key, value in (("total_steps", args.total_steps), ("workers", args.workers)):
        if value is not None:
            if value < 1:
                raise UserError(f"--{key.replace('_', '-')} must be at least 1, got {value}")
            tables["train"][key] = value
    if args.minutes is not None:
        if not args.minutes > 0:
            raise UserError(f"--minutes must be positive, got {args.minutes}")
        tables["train"]["minutes"] = args.minutes
    backend = args.backend or scenario.header.backend
    physics = scenario.header.physics if backend == "mujoco" else None
    spec = train_spec(tables, seed=seed, backend=backend, physics=physics)
    out = Path(args.out or Path("runs") / scenario.name / variant.name / f"seed_{seed}")
    trainer = args.trainer or scenario.header.trainer
    row = run_training(spec, out, args.quiet, trainer, ray_options(args, trainer))
    print(
        f"trained {scenario.name}/{variant.name} seed {seed} in {out}: step {row['step']:,} "
        f"({row['wall_seconds']:.0f} s), "
        f"team success {row['team_success']:.3f}, SPL {row['spl']:.3f}, "
        f"reward {row['reward']:.3f}, timeout {row['timeout']:.3f}"
    )
    return 0


def ray_options(args: argparse.Namespace, trainer: str) -> dict:
    """The Ray-only flags given, as ``learners.training.ray_a3c.RayOptions`` fields."""
    given = {
        "address": args.address,
        "ray_num_cpus_per_worker": args.ray_num_cpus_per_worker,
        "ray_num_gpus_per_worker": args.ray_num_gpus_per_worker,
    }
    given = {k: v for k, v in given.items() if v is not None}
    if given and trainer != "ray":
        flags = ", ".join("--" + k.replace("_", "-") for k in given)
        verb = "needs" if len(given) == 1 else "need"
        raise UserError(f"{flags} {verb} --trainer ray (the trainer is {trainer!r})")
    return given


def run_training(
    spec, out: Path, quiet: bool, trainer: str = "local", options: dict | None = None
) -> dict:
    from learners.training.supervisor import TrainingError

    try:
        if trainer == "ray":
            return run_ray(spec, out, quiet, options or {})
        return trainer_function(trainer)(spec, out, quiet=quiet)
    except TrainingError as exc:
        raise UserError(str(exc).splitlines()[0]) from None


def run_ray(spec, out: Path, quiet: bool, options: dict) -> dict:
    from learners.training.ray_a3c import RayOptions, train

    try:
        ray_options = RayOptions(**options)
    except ValueError as exc:
        raise UserError(f"bad Ray option: {exc}") from None
    return train(spec, out, quiet=quiet, options=ray_options)
