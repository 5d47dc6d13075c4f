"""The ``mjnav`` command: one subcommand per module in ``mjnav.cli``.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``. A user's mistake (``UserError``, ``ConfigError``, a missing
file) prints one line to stderr and exits with code 2, without a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import sys
from collections.abc import Sequence

from mjnav.world.config import ConfigError
from mjnav.world.errors import UserError

#: Command modules in ``mjnav.cli``, in the order ``--help`` lists them.
COMMANDS: tuple[str, ...] = (
    "run",
    "train",
    "eval",
    "transfer",
    "report",
    "bench",
    "video",
    "doctor",
)


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="mjnav",
        description="mjnav: multi-robot cooperative navigation on a MuJoCo and a grid backend.",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    for name in COMMANDS:
        module = importlib.import_module(f"mjnav.cli.{name}")
        # argparse %-formats help strings (not descriptions): "95% CI" must reach it as "95%% CI"
        cmd = sub.add_parser(module.NAME, help=module.HELP.replace("%", "%%"),
                             description=module.HELP)  # fmt: skip
        module.add_arguments(cmd)
        cmd.set_defaults(_run=module.run)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args._run(args) or 0)
    except (UserError, ConfigError, FileNotFoundError) as exc:
        print(f"mjnav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt:
        print(f"mjnav {args.command}: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())
