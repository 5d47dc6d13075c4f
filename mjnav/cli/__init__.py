"""The ``mjnav`` command: one subcommand per module in ``mjnav.cli``.

Each command module defines ``NAME``, ``HELP``, ``add_arguments(parser)`` and
``run(args) -> int``. A user's mistake (``UserError``, ``ConfigError``, a missing
file) prints one line to stderr and exits with code 2, without a traceback. Ctrl-C and
SIGTERM (``kill``) both end a command through ``KeyboardInterrupt``, so a trainer stops
its workers and checkpoints on the way out. ``main`` then returns 130 or 143; the
``mjnav`` executable (``entry``) ends by the signal itself, as a shell expects of a job
it interrupted (a script run under ``bash`` stops at a Ctrl-C instead of going on).
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import importlib
import os
import signal
import sys
import threading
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
    "export",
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
        cmd = sub.add_parser(
            module.NAME, help=module.HELP.replace("%", "%%"), description=module.HELP
        )
        module.add_arguments(cmd)
        cmd.set_defaults(_run=module.run)
    return parser


class Terminated(KeyboardInterrupt):
    """SIGTERM, raised where the command is, so that it unwinds as Ctrl-C does."""


def _terminate(signum: int, frame: object) -> None:
    raise Terminated


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    in_main = threading.current_thread() is threading.main_thread()
    previous = signal.signal(signal.SIGTERM, _terminate) if in_main else None
    try:
        return int(args._run(args) or 0)
    except (UserError, ConfigError, FileNotFoundError) as exc:
        print(f"mjnav {args.command}: error: {exc}", file=sys.stderr)
        return 2
    except KeyboardInterrupt as exc:
        terminated = isinstance(exc, Terminated)
        how = "terminated (SIGTERM)" if terminated else "interrupted"
        print(f"mjnav {args.command}: {how}", file=sys.stderr)
        return 128 + (signal.SIGTERM if terminated else signal.SIGINT)
    finally:
        if previous is not None:
            signal.signal(signal.SIGTERM, previous)


def entry() -> None:
    """The ``mjnav`` executable and ``python -m mjnav``: ``main``, and after an interrupt
    the exit by its signal (130/143 in a shell), after the exit handlers have run."""
    code = main()
    interrupts = {128 + signal.SIGINT: signal.SIGINT, 128 + signal.SIGTERM: signal.SIGTERM}
    if code in interrupts:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(OSError, ValueError):  # a pipe the same Ctrl-C closed
                stream.flush()
        atexit._run_exitfuncs()  # what a normal exit runs, then the default action of the signal
        signal.signal(interrupts[code], signal.SIG_DFL)
        os.kill(os.getpid(), interrupts[code])
    sys.exit(code)


if __name__ == "__main__":
    entry()
