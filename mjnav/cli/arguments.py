"""Options that several ``mjnav`` subcommands share."""

from __future__ import annotations

import argparse


def add_scenario_arguments(parser: argparse.ArgumentParser) -> None:
    """The scenario to load and ``--set`` overrides of its base tables (run, train)."""
    parser.add_argument(
        "scenario", help="scenario name (scenarios/NAME.toml) or path to a TOML file"
    )
    parser.add_argument(
        "--set",
        action="append",
        default=[],
        metavar="TABLE.KEY=VALUE",
        help="override a base-table value, e.g. --set env.size=9 (repeatable)",
    )
