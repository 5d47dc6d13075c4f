"""``mjnav bench``: print throughput figures (benchmarks, not tests)."""

from __future__ import annotations

import argparse

from mjnav.config import NavConfig
from mjnav.errors import UserError

NAME = "bench"
HELP = (
    "Print throughput figures: 'grid' (PettingZoo env, batch at B=1/64/1024, MiniGrid "
    "beside), 'physics' (MuJoCo decision steps/s beside the bare loop and Memory Maze), "
    "'rgcn' (dense R-GCN against PyG's RGCNConv), 'baselines' (1,000-episode calibration), "
    "'train' (agent-steps/s of the whole training loop beside env-only and forward-only)."
)

TARGETS = ("grid", "physics", "rgcn", "baselines", "train")
#: Benchmarks that live as scripts in the repository's benchmarks/ folder.
SCRIPTS = {
    "physics": "bench_physics.py",
    "rgcn": "bench_rgcn.py",
    "baselines": "bench_baselines.py",
    "train": "bench_train.py",
}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", choices=TARGETS, help="what to measure")
    parser.add_argument("--seconds", type=float, default=3.0, help="time per figure (default: 3)")
    parser.add_argument("--comm-bits", type=int, default=6, help="grid: message bits (default: 6)")
    parser.add_argument(
        "script_args",
        nargs=argparse.REMAINDER,
        help="physics/rgcn/baselines/train: arguments passed on to the script",
    )


def run_script(target: str, argv: list[str]) -> int:
    import runpy
    import sys
    from pathlib import Path

    script = Path(__file__).resolve().parents[2] / "benchmarks" / SCRIPTS[target]
    if not script.is_file():
        raise UserError(
            f"the {target} benchmark is a script of the source checkout ({script} is missing)"
        )
    saved = sys.argv
    sys.argv = [str(script), *argv]
    try:
        runpy.run_path(str(script), run_name="__main__")
    finally:
        sys.argv = saved
    return 0


def run(args: argparse.Namespace) -> int:
    if args.target in SCRIPTS:
        return run_script(args.target, [a for a in args.script_args if a != "--"])
    if args.seconds <= 0:
        raise UserError(f"--seconds must be positive, got {args.seconds}")
    from mjnav.bench_grid import run_grid_benchmark

    config = NavConfig(comm_bits=args.comm_bits)
    print(
        f"grid benchmark: 15×15, density {config.density}, {config.n_agents} agents, "
        f"{config.view}×{config.view} view, {config.comm_bits}-bit messages, random actions, 1 process"
    )
    figures = run_grid_benchmark(args.seconds, config)
    minigrid = next((f for f in figures if f.name.startswith("MiniGrid")), None)
    for f in figures:
        ratio = (
            f"  ({f.agent_steps_per_s / minigrid.agent_steps_per_s:6.1f}× MiniGrid)"
            if minigrid
            else ""
        )
        print(f"  {f.name:<36} {f.agent_steps_per_s:>12,.0f} agent-steps/s{ratio}")
    if minigrid is None:
        print("  (install minigrid to measure MiniGrid beside: pip install -e '.[bench]')")
    return 0
