"""``mjnav bench``: every target of the registry is a module with ``main``; options pass on."""

import importlib

import pytest

from mjnav.bench import BENCHMARKS
from mjnav.cli import build_parser, main


def test_every_benchmark_is_a_module_with_main_and_the_cli_offers_exactly_them():
    for name, (module, what) in BENCHMARKS.items():
        assert callable(importlib.import_module(f"mjnav.bench.{module}").main), name
        assert what
    bench = build_parser()._subparsers._group_actions[0].choices["bench"]
    target = next(a for a in bench._actions if a.dest == "target")
    assert tuple(target.choices) == tuple(BENCHMARKS)


def test_grid_benchmark_runs_with_its_own_options(capsys):
    assert main(["bench", "grid", "--", "--seconds", "0.2", "--comm-bits", "0"]) == 0
    out = capsys.readouterr().out
    assert "0-bit messages" in out and "agent-steps/s" in out


def test_a_bad_benchmark_option_is_one_line_not_a_traceback(capsys):
    with pytest.raises(SystemExit) as info:
        main(["bench", "grid", "--seconds", "-1"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "--seconds must be positive, got -1.0" in err and "Traceback" not in err
    with pytest.raises(SystemExit):
        main(["bench", "lidar"])
    assert "invalid choice: 'lidar'" in capsys.readouterr().err
