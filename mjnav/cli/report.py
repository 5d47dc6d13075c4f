"""``mjnav report RUN_DIR``: write report.md and plots for a scenario run directory."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from mjnav.world.errors import UserError

NAME = "report"
HELP = (
    "Write RUN_DIR/report.md with tables (mean ± 95% CI over seeds) and plots in the paper's form."
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("run_dir", help="a directory written by 'mjnav run' or 'mjnav train'")
    parser.add_argument("--title", default="", help="report title (default: the scenario name)")


def run(args: argparse.Namespace) -> int:
    from mjnav.experiments.report import write_report

    run_dir = Path(args.run_dir)
    if not run_dir.is_dir():
        raise UserError(f"run directory {str(run_dir)!r} does not exist")
    meta_path = run_dir / "scenario.json"
    meta = json.loads(meta_path.read_text()) if meta_path.exists() else {}
    if not meta and not any(run_dir.glob("*/seed_*/metrics.csv")):
        raise UserError(f"{str(run_dir)!r} holds no scenario run (no */seed_*/metrics.csv)")
    path = write_report(
        run_dir,
        title=args.title or meta.get("name", run_dir.name),
        description=meta.get("description", ""),
        curves_metrics=meta.get("curves", ("reward", "timeout")),
        bars=meta.get("bars", ()),
        command=meta.get("command", ""),
        commands=meta.get("commands", ()),
    )
    print(f"wrote {path}")
    return 0
