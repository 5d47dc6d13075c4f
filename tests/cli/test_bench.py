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


def test_signalling_game_shows_the_goal_to_the_sender_only_on_the_target_side():
    import numpy as np

    from mjnav.bench.signal import views
    from mjnav.world.maze import MOVES
    from mjnav.world.tiles import Tile

    targets = np.arange(len(MOVES))
    sender, receiver = views(targets)
    for side, (dr, dc) in enumerate(MOVES):
        goal = np.argwhere(sender[side] == Tile.GOAL)
        assert goal.tolist() == [[1 + dr, 1 + dc]]
        assert sender[side, 1, 1] == Tile.SELF
    assert not (receiver == Tile.GOAL).any() and (receiver[:, 1, 1] == Tile.SELF).all()


def test_signal_benchmark_runs_every_gradient_path_and_rejects_bad_bits(capsys):
    assert main(["bench", "signal", "--seeds", "1", "--updates", "4", "--batch", "8"]) == 0
    out = capsys.readouterr().out
    for gradient in ("both", "straight-through", "policy-gradient"):
        assert f"| {gradient} | 0 |" in out and f"| {gradient} | solved | 0 of 1 |" in out
    with pytest.raises(SystemExit) as info:
        main(["bench", "signal", "--bits", "1"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "bits=1" in err and "Traceback" not in err


def test_a_train_benchmark_filter_that_matches_nothing_names_the_cases_before_training(capsys):
    with pytest.raises(SystemExit) as info:
        main(["bench", "train", "--only", "no abstraction"])
    assert info.value.code == 2
    captured = capsys.readouterr()
    assert "--only 'no abstraction' matches no case" in captured.err
    assert "quickstart policy (9×9)" in captured.err and "Traceback" not in captured.err
    assert "train loop" not in captured.out


def test_a_benchmark_whose_optional_package_is_missing_names_the_extra_in_one_line(
    monkeypatch, capsys
):
    import sys

    monkeypatch.setitem(sys.modules, "torch_geometric", None)  # import raises ModuleNotFoundError
    monkeypatch.delitem(sys.modules, "mjnav.bench.rgcn", raising=False)
    assert main(["bench", "rgcn"]) == 2
    err = capsys.readouterr().err
    assert "mjnav bench rgcn needs the package 'torch_geometric'" in err
    assert 'pip install -e ".[test]"' in err and "Traceback" not in err


def test_profile_benchmark_times_each_batch_size_and_lists_operators(capsys):
    args = ["bench", "profile", "--only", "quickstart", "--copies", "2,4", "--rollouts", "1"]
    assert main([*args, "--rows", "5"]) == 0
    out = capsys.readouterr().out
    assert "quickstart policy (9×9): rollout and backward" in out
    assert "    2 copies:" in out and "    4 copies:" in out and "Self CPU" in out
    with pytest.raises(SystemExit) as info:
        main(["bench", "profile", "--copies", "32,x"])
    assert info.value.code == 2
    assert "'32,x' is invalid: expected positive integers" in capsys.readouterr().err


def test_profile_benchmark_times_the_graph_encoder_alone(capsys):
    args = ["bench", "profile", "--perception", "--only", "mlp, 0", "--batches", "4,6"]
    assert main([*args, "--acting", "3", "--seconds", "0.03", "--rows", "5"]) == 0
    out = capsys.readouterr().out
    assert "paper 8 layers, mlp, 0 bits: graph encoder on one thread" in out
    assert "forward + backward,     4 views:" in out and "forward, no grad,       3 views:" in out
    assert "Self CPU" in out


def test_train_benchmark_rejects_a_batch_override_below_one_in_one_line(capsys):
    for flag in ("--copies", "--t-max"):
        with pytest.raises(SystemExit) as info:
            main(["bench", "train", "--only", "quickstart", flag, "0"])
        assert info.value.code == 2
        err = capsys.readouterr().err
        assert f"{flag} 0 is invalid: expected a positive integer" in err
        assert "Traceback" not in err
    # PPO splits the copies into 4 minibatches: 2 copies are refused before training
    with pytest.raises(SystemExit) as info:
        main(["bench", "train", "--only", "quickstart", "--copies", "2"])
    assert info.value.code == 2
    err = capsys.readouterr().err
    assert "quickstart policy (9×9), ppo:" in err and "Traceback" not in err


def test_ceiling_counts_every_product_of_a_shared_graph_layer():
    from dataclasses import replace

    from mjnav.bench.ceiling import forward_macs
    from mjnav.bench.train import cases

    quick = next(case for case in cases() if case.name.startswith("quickstart"))
    shallow = replace(quick, policy={**quick.policy, "encoder_layers": 2})
    deeper = replace(quick, policy={**quick.policy, "encoder_layers": 3})
    # One more 16-wide layer on the 49-node view: H·V_k for 2 bases and the root
    # weight, then the (N, 2N) mixed adjacency times the projected states; and once per
    # forward of each agent's own policy (3 views), the 14 relations' adjacency mixed
    # into the 2 bases.
    layer = 49 * 16 * 16 * 3 + 49 * 98 * 16 + 49 * 49 * 14 * 2 / 3
    assert forward_macs(deeper, 3) - forward_macs(shallow, 3) == pytest.approx(layer)


def test_ceiling_benchmark_prints_a_ceiling_per_policy(capsys):
    assert main(["bench", "ceiling", "--only", "quickstart", "--copies", "2"]) == 0
    out = capsys.readouterr().out
    assert "G multiply-adds/s" in out and "quickstart policy (9×9)" in out
    with pytest.raises(SystemExit) as info:
        main(["bench", "ceiling", "--workers", "0"])
    assert info.value.code == 2
    assert "expected ≥ 1 each" in capsys.readouterr().err
