"""``mjnav bench``: print throughput figures (benchmarks, not tests)."""

from __future__ import annotations

import argparse
import importlib

from mjnav.bench import BENCHMARKS
from mjnav.world.errors import UserError

# Optional packages a benchmark imports, and the extra of pyproject.toml that installs each.
EXTRA_OF = {"torch_geometric": "test", "minigrid": "bench", "ray": "ray"}

NAME = "bench"
HELP = (
    "Print benchmark figures: "
    + "; ".join(f"'{name}' ({what})" for name, (_, what) in BENCHMARKS.items())
    + ". Options after TARGET go to the benchmark (mjnav bench TARGET --help)."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("target", choices=tuple(BENCHMARKS), help="what to measure")
    parser.add_argument(
        "options",
        nargs=argparse.REMAINDER,
        help="the benchmark's own options, e.g. --seconds 30 (a leading -- is dropped)",
    )


def run(args: argparse.Namespace) -> int:
    try:
        module = importlib.import_module(f"mjnav.bench.{BENCHMARKS[args.target][0]}")
    except ModuleNotFoundError as exc:
        missing = (exc.name or "").split(".")[0]
        if missing not in EXTRA_OF:
            raise
        raise UserError(
            f"mjnav bench {args.target} needs the package {missing!r}, which is not installed: "
            f'pip install -e ".[{EXTRA_OF[missing]}]" installs it'
        ) from exc
    module.main([a for a in args.options if a != "--"])
    return 0
