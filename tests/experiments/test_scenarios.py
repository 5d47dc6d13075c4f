"""Scenario files, the mjnav commands end to end on a tiny budget, and resuming a run."""

import json
import multiprocessing as mp
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from learners.training.checkpoint import load_checkpoint
from mjnav.cli import main
from mjnav.experiments.runner import Job, run_jobs
from mjnav.experiments.scenario import SCENARIO_DIR, load_scenario
from mjnav.world.config import ConfigError
from tests.conftest import tiny_toml

TINY = tiny_toml()


def test_every_scenario_file_parses_and_validates():
    files = sorted(SCENARIO_DIR.glob("*.toml"))
    names = {p.stem for p in files}
    assert {
        "quickstart",
        "paper_fig2_abstraction",
        "paper_fig3_generalization",
        "paper_fig4_relations",
        "paper_fig5_comm",
        "sim2grid",
        "comm_goal",
        "comm_goal_3",
    } <= names
    for path in files:
        scenario = load_scenario(path)
        assert scenario.name == path.stem
        assert path.read_text().startswith("#"), (
            f"{path.name} must say in its header what it reproduces"
        )
        assert scenario.variants and scenario.header.seeds


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        (("density = 0.0", "densty = 0.0"), "unknown NavConfig key 'densty'"),
        (("hidden = 8", "hiden = 8"), "hiden"),
        (("t_max = 5", "t_max = 'five'"), "t_max"),
        (('backend = "mujoco"\nepisodes = 1', 'backend = "pybullet"\nepisodes = 1'), "pybullet"),
        (('bars = ["grid"]', 'bars = ["nowhere"]'), "nowhere"),
        (("[report]", "[reprot]"), "reprot"),
    ],
)
def test_bad_scenarios_name_the_key(tmp_path, edit, match):
    path = tmp_path / "bad.toml"
    path.write_text(TINY.replace(*edit))
    with pytest.raises(ConfigError, match=match):
        load_scenario(path)


def test_cli_prints_one_line_for_a_bad_scenario(tmp_path, capsys):
    path = tmp_path / "bad.toml"
    path.write_text(TINY.replace("density = 0.0", "densty = 0.0"))
    assert main(["run", str(path)]) == 2
    err = capsys.readouterr().err
    assert "densty" in err and "Traceback" not in err and len(err.strip().splitlines()) == 1
    assert main(["run", "no_such_scenario"]) == 2
    assert "unknown scenario 'no_such_scenario'" in capsys.readouterr().err


def test_cli_prints_one_line_when_training_fails(tiny_scenario, tmp_path, capsys, monkeypatch):
    import mjnav.experiments.runner
    from learners.training.supervisor import TrainingError

    def failing(*args, **kwargs):
        raise TrainingError("worker 0 died (killed by signal SIGKILL) after 3 restarts\ndetail")

    monkeypatch.setattr(mjnav.experiments.runner, "run_scenario", failing)
    path = tiny_scenario
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "worker 0 died (killed by signal SIGKILL)" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    root = tmp_path_factory.mktemp("tiny")
    path = root / "tiny.toml"
    path.write_text(TINY)
    out = root / "out"
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    return path, out


def test_run_writes_every_phase(tiny_run):
    _, out = tiny_run
    for variant in ("none", "mlp"):
        seed = out / variant / "seed_3"
        assert (seed / "checkpoint.pt").exists() and (seed / "train_done.json").exists()
        rows = (seed / "metrics.csv").read_text().splitlines()
        assert rows[0].startswith("step,") and len(rows) >= 3  # header + two evaluations
        grid = json.loads((seed / "eval" / "grid.json").read_text())
        assert grid["metrics"]["team_success"]["n"] == 2 and grid["backend"] == "grid"
        physics = json.loads((seed / "eval" / "mujoco_oracle.json").read_text())
        assert "perception_accuracy" in physics["metrics"] and physics["physics"] == {
            "perception": "oracle"
        }
    assert list((out / "videos").glob("*.mp4"))
    report = (out / "report.md").read_text()
    assert "## Evaluation `grid`" in report and "Sim-to-grid transfer" in report
    baseline = json.loads((out / "baseline-random" / "seed_0" / "eval" / "grid.json").read_text())
    assert baseline["metrics"]["team_success"]["n"] == 2 and baseline["seed"] == grid["seed"]
    assert "| baseline-random | 1 |" in report
    for png in ("curve_reward.png", "curve_timeout.png", "bars_grid.png"):
        assert (out / "plots" / png).stat().st_size > 1000


def test_run_ends_with_the_summary_of_its_headline_and_where_to_look(tiny_run, capsys):
    path, out = tiny_run
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0  # all done: skipped
    lines = capsys.readouterr().out.strip().splitlines()
    start = lines.index("== tiny: summary ==")
    summary = "\n".join(lines[start:])
    assert "grid evaluation, 2 episodes, the same for every row:" in summary
    for row in ("none", "mlp", "random moves"):
        assert f"  {row} " in summary
    assert f"Report: {out / 'report.md'} (Markdown" in summary
    assert lines[-1] == f"Training curves: tensorboard --logdir {out}"


def test_eval_reproduces_the_runs_evaluation_and_takes_a_folder_of_runs(tiny_run, capsys, tmp_path):
    _, out = tiny_run
    seed = out / "none" / "seed_3"
    assert (
        main(["eval", "--run", str(seed), "--episodes", "2", "--json", str(tmp_path / "e.json")])
        == 0
    )
    again = json.loads((tmp_path / "e.json").read_text())["metrics"]
    saved = json.loads((seed / "eval" / "grid.json").read_text())
    assert again == saved["metrics"]
    assert saved["schedule"] == "full_batch"  # how a replay must play it
    capsys.readouterr()
    # the scenario's folder: every run in it (not the baselines' folders, which hold none)
    assert main(["eval", "--run", str(out), "--episodes", "2"]) == 0
    lines = capsys.readouterr().out.splitlines()
    assert lines[0] == f"{out} holds 2 trained runs; evaluating each"
    assert [line.split()[0] for line in lines[1:3]] == [str(out / "mlp" / "seed_3"), str(seed)]
    assert main(["eval", "--run", str(out / "videos"), "--episodes", "1"]) == 2
    assert "holds no trained run" in capsys.readouterr().err


def test_report_command_writes_the_report_the_run_writes(tiny_run, capsys):
    from mjnav.experiments.reports.report import ReportSpec, write_report
    from mjnav.experiments.runner import report_phase

    path, out = tiny_run
    scenario = load_scenario(path)
    meta = json.loads((out / "scenario.json").read_text())
    by_run = report_phase(scenario, out).read_text()
    # What the run's report was built from before it read scenario.json: the scenario.
    spec = ReportSpec(
        title=scenario.name,
        description=scenario.header.description,
        curves=tuple(scenario.report.curves),
        bars=tuple(scenario.report.bars),
        commands=tuple(meta["commands"]),
    )
    from_scenario = write_report(out, spec).read_text()
    assert by_run == from_scenario
    assert by_run.startswith("# tiny\n") and "two variants, one seed" in by_run
    assert "(plots/bars_grid.png)" in by_run and "(plots/curve_timeout.png)" in by_run
    assert main(["report", str(out)]) == 0
    assert (out / "report.md").read_text() == by_run
    assert main(["report", str(out), "--title", "Renamed"]) == 0
    renamed = (out / "report.md").read_text()
    assert (
        renamed.startswith("# Renamed\n") and renamed.split("\n", 1)[1] == by_run.split("\n", 1)[1]
    )
    assert main(["report", str(out)]) == 0  # the fixture's report as the run wrote it


def test_report_command_names_a_broken_scenario_json_in_one_line(tmp_path, capsys):
    for text in ("null", "[1, 2]", "{not json"):
        (tmp_path / "scenario.json").write_text(text)
        assert main(["report", str(tmp_path)]) == 2
        err = capsys.readouterr().err
        assert "scenario.json" in err and "Traceback" not in err
        assert len(err.strip().splitlines()) == 1
    (tmp_path / "scenario.json").unlink()
    (tmp_path / "scenario.json").mkdir()  # unreadable as a file, even for root
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "scenario.json" in err and "cannot be read" in err and "Traceback" not in err


def test_report_command_names_a_damaged_metrics_csv_or_eval_json_in_one_line(tmp_path, capsys):
    seed = tmp_path / "v" / "seed_0"
    seed.mkdir(parents=True)
    (seed / "metrics.csv").write_text("step,reward\n1000,0.5\n2000,0.7\nx00,0.9\n")
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "metrics.csv" in err and "line 4" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    (seed / "metrics.csv").write_text("step,reward\n1000,0.5\n2000,0.7\n")
    (seed / "eval").mkdir()
    (seed / "eval" / "density_0.15.json").write_text('{"metrics": {"reward": ')
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "density_0.15.json" in err and "Traceback" not in err
    assert len(err.strip().splitlines()) == 1
    (seed / "eval" / "density_0.15.json").unlink()
    assert main(["report", str(tmp_path)]) == 0  # the mended run reports
    assert "wrote" in capsys.readouterr().out


def test_report_command_keeps_the_videos_section(tiny_run, capsys):
    _, out = tiny_run
    (video,) = sorted((out / "videos").glob("*.mp4"))
    cut = out / "videos" / "none_seed1_grid.partial.mp4"  # a film an interrupt cut off
    cut.write_bytes(b"")
    (out / "report.md").unlink()
    try:
        assert main(["report", str(out)]) == 0
    finally:
        cut.unlink()
    report = (out / "report.md").read_text()
    assert "## Videos" in report and f"(videos/{video.name})" in report
    assert "partial" not in report
    assert "## Evaluation `grid`" in report


def test_rerun_skips_what_is_done(tiny_run, capsys):
    path, out = tiny_run
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*.json") if "eval" in p.parts}
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    log = capsys.readouterr().out
    # train + two evals per variant, the baseline's eval, the video
    assert log.count("done, skipped") == 2 * (1 + 2) + 1 + 1
    assert before == {p: p.stat().st_mtime_ns for p in before}


def test_eval_workers_give_the_same_results(tiny_run, tmp_path, capsys):
    import shutil

    path, out = tiny_run
    again = tmp_path / "again"
    shutil.copytree(out, again)
    written = sorted(p.relative_to(again) for p in again.rglob("eval/*.json"))
    assert len(written) == 2 * 2 + 1  # two evals per variant and the baseline's
    for p in written:
        (again / p).unlink()
    shutil.rmtree(again / "baseline-random")
    assert main(["run", str(path), "--out", str(again), "--quiet", "--eval-workers", "2"]) == 0
    log = capsys.readouterr().out
    assert log.count("(queued for 2 worker processes)") == 5 and log.count("finished in") == 5
    for p in written:
        first, second = (json.loads((root / p).read_text()) for root in (out, again))
        assert first.pop("wall_s") >= 0 and second.pop("wall_s") >= 0
        assert first == second, p
    assert main(["run", str(path), "--out", str(again), "--eval-workers", "0"]) == 2
    assert "--eval-workers must be at least 1, got 0" in capsys.readouterr().err


def test_a_finished_run_resumed_trains_nothing_and_loses_nothing(tiny_run, capsys):
    # (resuming part-way through: learners/training/test_a3c.py)
    path, out = tiny_run
    seed = out / "none" / "seed_3"
    (seed / "train_done.json").unlink()
    (seed / "eval" / "grid.json").unlink()
    curve_before = (seed / "metrics.csv").read_text()
    assert main(["run", str(path), "--out", str(out), "--quiet"]) == 0
    assert "none seed 3: resuming" in capsys.readouterr().out
    # the checkpoint already holds the whole budget: nothing is trained again or lost
    assert (seed / "metrics.csv").read_text() == curve_before
    assert (seed / "train_done.json").exists() and (seed / "eval" / "grid.json").exists()


def test_a_later_run_keeps_the_command_that_started_the_run(tiny_run, capsys, monkeypatch):
    path, out = tiny_run
    first = json.loads((out / "scenario.json").read_text())["commands"]
    assert len(first) == 1 and first[0].startswith("mjnav ")
    main(["run", str(path), "--out", str(out), "--quiet"])  # the same command again
    assert json.loads((out / "scenario.json").read_text())["commands"] == first
    monkeypatch.setattr(sys, "argv", ["mjnav", "run", "tiny", "--eval-workers", "2"])
    assert main(["run", str(path), "--out", str(out), "--quiet", "--eval-workers", "2"]) == 0
    capsys.readouterr()
    meta = json.loads((out / "scenario.json").read_text())
    later = "mjnav run tiny --eval-workers 2"
    assert meta["commands"] == [*first, later] and meta["command"] == later
    report = (out / "report.md").read_text()
    assert f"- Command: `{first[0]}`" in report
    assert f"- Resumed or re-evaluated with: `{later}`" in report
    # `mjnav report` rewrites it the same way.
    assert main(["report", str(out)]) == 0
    assert (out / "report.md").read_text().count(f"`{later}`") == 1


def test_the_command_history_survives_what_an_old_or_broken_scenario_json_holds(tmp_path):
    from mjnav.experiments.runner import command_history

    meta = tmp_path / "scenario.json"
    assert command_history(tmp_path, "mjnav run a") == ["mjnav run a"]  # no file yet
    assert command_history(tmp_path, "") == []
    for text, expected in [
        ('{"command": "mjnav run a"}', ["mjnav run a", "mjnav run b"]),  # before the history
        ('{"commands": ["mjnav run a", "mjnav run b"]}', ["mjnav run a", "mjnav run b"]),
        ('{"commands": "mjnav run a"}', ["mjnav run b"]),  # not a list: no history
        ("null", ["mjnav run b"]),
        ("{broken", ["mjnav run b"]),
    ]:
        meta.write_text(text)
        assert command_history(tmp_path, "mjnav run b") == expected, text
    meta.write_bytes(b"\xff\xfe")  # not UTF-8
    assert command_history(tmp_path, "mjnav run b") == ["mjnav run b"]


def test_a_run_with_other_settings_is_neither_skipped_nor_resumed(tiny_run, capsys):
    path, out = tiny_run
    before = {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()}
    # a finished 60-step run must not stand in for 120 steps, nor one resume on another
    # schedule; the refusal names the setting and changes nothing
    assert main(["run", str(path), "--out", str(out), "--quiet", "--total-steps", "120"]) == 2
    err = capsys.readouterr().err
    assert "train.total_steps: run 60, asked 120" in err and "--out" in err
    assert len(err.strip().splitlines()) == 1
    assert main(["run", str(path), "--out", str(out), "--quiet", "--set", "train.lr=0.01"]) == 2
    assert "train.lr: run 0.0001, asked 0.01" in capsys.readouterr().err
    assert {p: p.stat().st_mtime_ns for p in out.rglob("*") if p.is_file()} == before


def test_eval_video_transfer_and_report_commands(tiny_run, tmp_path, capsys):
    _, out = tiny_run
    run_dir = str(out / "mlp" / "seed_3")
    assert (
        main(["eval", "--run", run_dir, "--episodes", "2", "--json", str(tmp_path / "g.json")]) == 0
    )
    assert (
        main(
            [
                "eval",
                "--run",
                run_dir,
                "--backend",
                "mujoco",
                "--perception",
                "camera",
                "--episodes",
                "1",
                "--density",
                "0.25",
                "--size",
                "9",
            ]
        )
        == 0
    )
    assert "perception_accuracy" in capsys.readouterr().out
    assert main(["video", "--run", run_dir, "--steps", "2", "--out", str(tmp_path / "v.mp4")]) == 0
    assert (tmp_path / "v.mp4").stat().st_size > 0
    assert (
        main(["transfer", "--run", run_dir, "--episodes", "1", "--json", str(tmp_path / "t.json")])
        == 0
    )
    data = json.loads((tmp_path / "t.json").read_text())
    assert set(data) >= {"grid", "mujoco_camera", "mujoco_oracle"}
    # The camera's realism from the command line: the camera setting carries it.
    assert (
        main(
            [
                "transfer",
                "--run",
                run_dir,
                "--episodes",
                "1",
                "--preset",
                "realistic",
                "--preset-level",
                "2",
                "--json",
                str(tmp_path / "r.json"),
            ]
        )
        == 0
    )
    data = json.loads((tmp_path / "r.json").read_text())
    assert data["mujoco_camera"]["physics"] == {
        "perception": "camera",
        "preset": "realistic",
        "preset_level": 2.0,
    }
    assert data["mujoco_oracle"]["physics"] == {"perception": "oracle"}
    assert (
        main(
            [
                "eval",
                "--run",
                run_dir,
                "--backend",
                "mujoco",
                "--preset",
                "realistic",
                "--episodes",
                "1",
                "--json",
                str(tmp_path / "e.json"),
            ]
        )
        == 0
    )
    assert json.loads((tmp_path / "e.json").read_text())["physics"]["preset"] == "realistic"
    assert main(["report", str(out)]) == 0
    # A user's mistakes: one line, exit code 2.
    capsys.readouterr()
    assert main(["eval", "--run", str(tmp_path / "nothing"), "--episodes", "1"]) == 2
    assert main(["eval", "--run", run_dir, "--perception", "oracle"]) == 2
    assert main(["eval", "--run", run_dir, "--preset", "realistic"]) == 2  # grid backend
    assert main(["eval", "--run", run_dir, "--backend", "mujoco", "--preset-level", "2"]) == 2
    assert main(["video", "--run", run_dir, "--backend", "grid", "--preset", "realistic"]) == 2
    assert main(["report", str(tmp_path / "nothing")]) == 2
    bad = tmp_path / "bad"
    bad.mkdir()
    (bad / "checkpoint.pt").write_bytes(b"not a checkpoint")
    assert main(["eval", "--run", str(bad), "--episodes", "1"]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and "corrupt" in err and len(err.strip().splitlines()) == 7


def test_train_command(tiny_scenario, tmp_path, capsys):
    path = tiny_scenario
    out = tmp_path / "train"
    assert (
        main(
            [
                "train",
                str(path),
                "--variant",
                "none",
                "--total-steps",
                "20",
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )
    assert "trained tiny/none seed 3" in capsys.readouterr().out
    assert (out / "checkpoint.pt").exists() and (out / "config.json").exists()
    assert main(["train", str(path), "--variant", "nope"]) == 2
    assert Path(out / "metrics.csv").exists()


def test_train_stops_on_its_wall_clock_budget(tiny_scenario, tmp_path, capsys):
    path = tiny_scenario
    out = tmp_path / "timed"
    args = [
        "train",
        str(path),
        "--variant",
        "none",
        "--total-steps",
        "100000000",
        "--minutes",
        "0.05",
        "--out",
        str(out),
        "--quiet",
    ]
    assert main(args) == 0
    counters = load_checkpoint(out / "checkpoint.pt")["counters"]  # written at the stop
    assert 3.0 <= counters["wall_seconds"] < 60.0  # stopped on time (3 s)
    assert counters["step"] < 100_000_000  # far before the step budget
    assert main(["train", str(path), "--minutes", "-1", "--out", str(out)]) == 2
    assert "--minutes must be positive" in capsys.readouterr().err


def test_a_killed_train_command_checkpoints_and_says_so_in_one_line(tiny_scenario, tmp_path):
    """``kill`` (SIGTERM) mid-training: the workers stop, the counted steps are
    checkpointed, the command says so in one line and ends by SIGTERM (143 in a shell),
    and the run resumes."""
    path = tiny_scenario
    out = tmp_path / "killed"
    args = [
        sys.executable,
        "-m",
        "mjnav",
        "train",
        str(path),
        "--variant",
        "none",
        "--total-steps",
        "100000000",
        "--out",
        str(out),
        "--quiet",
    ]
    env = {**os.environ, "MUJOCO_GL": os.environ.get("MUJOCO_GL", "egl")}
    proc = subprocess.Popen(
        args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=env
    )
    try:
        deadline = time.monotonic() + 120
        while not (out / "metrics.csv").exists():  # the first evaluation, at 30 steps
            assert proc.poll() is None and time.monotonic() < deadline, proc.stderr.read()
            time.sleep(0.2)
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=60)
    finally:
        proc.kill()
    assert proc.returncode == -signal.SIGTERM, stderr  # ended by the signal, not exit(143)
    lines = stderr.strip().splitlines()  # a library's warning may come before the last line
    assert "Traceback" not in stderr and lines, stderr
    assert lines[-1] == "mjnav train: terminated (SIGTERM)"
    assert sum(line.startswith("mjnav") for line in lines) == 1  # the command's one line
    step = load_checkpoint(out / "checkpoint.pt")["counters"]["step"]
    assert step >= 30 and f"interrupted at step {step:,}" in stdout
    assert (
        main(
            [
                "train",
                str(path),
                "--variant",
                "none",
                "--total-steps",
                str(step + 10),
                "--out",
                str(out),
                "--quiet",
            ]
        )
        == 0
    )


def test_an_interrupted_job_pool_ends_its_workers_at_once():
    """A KeyboardInterrupt that reached the parent alone (as SIGTERM does) does not wait
    for the jobs in the worker processes."""
    jobs = [Job(f"[eval] sleep {i}", time.sleep, (120.0,)) for i in range(3)]
    log: list[str] = []
    done = threading.Event()

    def interrupt() -> None:  # once every job is queued, then again should one be lost
        while len(log) < len(jobs) and not done.wait(0.1):
            pass
        while not done.wait(2.0):  # 10 s apart: a repeat must not cut the pool's own stop short
            os.kill(os.getpid(), signal.SIGINT)
            done.wait(8.0)

    start = time.monotonic()
    # A suite started in the background (`cmd &`, nohup) inherits SIGINT ignored: Ctrl-C's
    # KeyboardInterrupt is what is tested here.
    previous = signal.signal(signal.SIGINT, signal.default_int_handler)
    sender = threading.Thread(target=interrupt)
    sender.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            run_jobs(jobs, workers=2, log=log.append)
    finally:
        done.set()
        sender.join()
        signal.signal(signal.SIGINT, previous)
    assert time.monotonic() - start < 60 and mp.active_children() == []
    assert len(log) == 3 and not any("finished" in line for line in log)


def test_a_ctrl_c_while_the_pool_starts_its_workers_does_not_kill_them():
    """Ctrl-C reaches the pool's processes too: one sent while they start up (before
    their initializer ignores it) leaves them running their jobs."""
    jobs = [Job(f"[eval] sleep {i}", time.sleep, (0.2,)) for i in range(3)]
    log: list[str] = []

    def interrupt_children(line: str) -> None:  # each queued line: just after a spawn
        log.append(line)
        for child in mp.active_children():
            os.kill(child.pid, signal.SIGINT)

    previous = signal.signal(signal.SIGINT, signal.default_int_handler)  # as in a terminal
    try:
        run_jobs(jobs, workers=2, log=interrupt_children)
    finally:
        signal.signal(signal.SIGINT, previous)
    finished = sorted(line.split(":")[0] for line in log if "finished in" in line)
    assert finished == [f"[eval] sleep {i}" for i in range(3)]  # every job ran to its end


def test_overrides_replace_base_values_and_are_checked(tiny_scenario):
    from mjnav.experiments.scenario import parse_override

    assert parse_override("env.size=9") == ("env", "size", 9)
    assert parse_override("policy.relations='local8'") == ("policy", "relations", "local8")
    assert parse_override("policy.abstractor=rgae") == ("policy", "abstractor", "rgae")
    path = tiny_scenario
    scenario = load_scenario(path, overrides=["env.size=9", "train.lr=0.001"])
    assert scenario.env["size"] == 9 and scenario.train["lr"] == 0.001
    with pytest.raises(ConfigError, match="TABLE.KEY=VALUE"):
        load_scenario(path, overrides=["size=9"])
    with pytest.raises(ConfigError, match="sise"):
        load_scenario(path, overrides=["env.sise=9"])


@pytest.mark.usefixtures("tiny_scenario")
def test_a_scenario_extends_another_table_by_table_and_entry_by_name(tmp_path):
    child = tmp_path / "longer.toml"
    child.write_text(
        """
[scenario]
extends = "tiny"
name = "tiny_longer"

[train]
total_steps = 120

[[variant]]
name = "mlp"
policy = { abstractor = "rgae" }

[[variant]]
name = "flat"
policy = { encoder = "flat", abstractor = "none" }
"""
    )
    parent, scenario = load_scenario(tmp_path / "tiny.toml"), load_scenario(child)
    assert scenario.name == "tiny_longer" and scenario.header.seeds == parent.header.seeds
    assert scenario.train == {**parent.train, "total_steps": 120}
    assert scenario.env == parent.env and scenario.evals == parent.evals
    assert [v.name for v in scenario.variants] == ["none", "mlp", "flat"]
    assert scenario.variant_config(scenario.variant("mlp"))["policy"]["abstractor"] == "rgae"
    assert scenario.variant("none") == parent.variant("none")
    # overrides apply after the merge
    assert load_scenario(child, overrides=["train.lr=0.01"]).train["total_steps"] == 120


@pytest.mark.parametrize(
    ("text", "match"),
    [
        ('[scenario]\nextends = "tiny"\n', "no name of its own"),
        ('[scenario]\nextends = "nowhere"\nname = "x"\n', "extends 'nowhere': unknown scenario"),
        (
            '[scenario]\nextends = "tiny"\nname = "x"\n[[variant]]\nname = "none"\n'
            "train = { totl_steps = 5 }\n",
            r"totl_steps.*\(tables inherited from .*tiny.toml\)",
        ),
        ('[scenario]\nextends = 3\nname = "x"\n', "extends=3 is invalid"),
        ('[scenario]\nextends = "child"\nname = "x"\n', "cycle: child.toml → child.toml"),
    ],
)
@pytest.mark.usefixtures("tiny_scenario")
def test_a_bad_extends_names_the_problem(tmp_path, text, match):
    (tmp_path / "child.toml").write_text(text)
    with pytest.raises(ConfigError, match=match):
        load_scenario(tmp_path / "child.toml")


def test_recipe_differences_ignore_operational_keys_and_keys_one_side_lacks():
    from mjnav.experiments.runner import recipe_differences

    saved = {
        "env": {"size": [15, 15]},
        "backend": "grid",
        "a3c": {"lr": 0.0005, "checkpoint_every_s": 300.0, "minutes": None, "old": 1},
    }
    same = {
        "env": {"size": (15, 15)},
        "backend": "grid",
        "a3c": {"lr": 0.0005, "checkpoint_every_s": 5.0, "minutes": None, "new": 2},
    }
    assert recipe_differences(saved, same) == []
    other = {"env": {"size": (9, 9)}, "a3c": {"lr": 0.001, "minutes": 30.0}, "backend": "mujoco"}
    assert sorted(recipe_differences(saved, other)) == [
        "backend: run 'grid', asked 'mujoco'",
        "env.size: run [15, 15], asked [9, 9]",
        "train.lr: run 0.0005, asked 0.001",
        "train.minutes: run None, asked 30.0",  # it paces a linear schedule: not operational
    ]


@pytest.mark.usefixtures("tiny_scenario")
def test_extends_chains_resolve_paths_beside_the_file_and_replace_entries_by_name(
    tmp_path, monkeypatch
):
    sub = tmp_path / "sub"
    sub.mkdir()
    (sub / "middle.toml").write_text(
        '[scenario]\nextends = "../tiny.toml"\nname = "middle"\nseeds = [0, 1]\n'
        '[[eval]]\nname = "grid"\nepisodes = 7\n'
        '[report]\ncurves = ["reward"]\n'
    )
    (sub / "last.toml").write_text(
        '[scenario]\nextends = "middle"\nname = "last"\n[video]\nmax_steps = 9\n'
    )
    monkeypatch.chdir(tmp_path.parent)  # a relative parent is found beside its child
    tiny, last = load_scenario(tmp_path / "tiny.toml"), load_scenario(sub / "last.toml")
    assert last.name == "last" and last.header.seeds == (0, 1)
    assert [e.name for e in last.evals] == ["grid", "mujoco_oracle"]
    assert last.evals[0].episodes == 7 and last.evals[0].baselines == ()
    assert last.report.curves == ("reward",) and last.report.bars == tiny.report.bars
    assert last.video.max_steps == 9 and last.video.backend == tiny.video.backend
    with pytest.raises(ConfigError, match="not by an override"):
        load_scenario(sub / "last.toml", overrides=["scenario.extends='tiny'"])


def test_the_8m_figures_change_only_the_budget_of_their_2m_figures_and_add_spl_comparisons():
    for name in ("paper_fig2_abstraction", "paper_fig4_relations", "paper_fig5_comm"):
        short, long = load_scenario(name), load_scenario(f"{name}_8m")
        assert long.train == {**short.train, "total_steps": 8_000_000, "eval_every": 500_000}
        assert (long.env, long.policy) == (short.env, short.policy)
        # The paper's claims are the 2M figure's; the 8M figure adds each held-out claim
        # in SPL, apart from them (reward sits near its ceiling at 8M).
        assert tuple(c for c in long.claims if c.paper) == short.claims
        added = [c for c in long.claims if not c.paper]
        assert added and all(c.metric == "spl" and c.eval for c in added)
        held_out = {c.name: c for c in short.claims if c.eval}
        for c in added:
            assert c.compare == held_out[c.name.removesuffix("_spl")].compare
        assert [v.name for v in long.variants] == [v.name for v in short.variants]
        assert long.evals == short.evals and long.analysis == short.analysis
    fig4 = load_scenario("paper_fig4_relations_8m")
    assert fig4.variant("all14").policies == "paper_fig2_abstraction_8m/mlp"
    fig3 = load_scenario("paper_fig3_generalization_8m")
    assert fig3.header.train_from == "paper_fig2_abstraction_8m"
    assert fig3.evals == load_scenario("paper_fig3_generalization").evals
    paper = tuple(c for c in fig3.claims if c.paper)
    assert paper == load_scenario("paper_fig3_generalization").claims
    assert [c.metric for c in fig3.claims if not c.paper] == ["spl"]


def test_a_reused_run_with_other_settings_is_refused(tiny_run, tmp_path, capsys):
    path, out = tiny_run
    child = path.parent / "reuse.toml"
    child.write_text(
        '[scenario]\nextends = "tiny"\nname = "reuse"\n'
        '[[variant]]\nname = "none"\npolicies = "out/none"\npolicy = { abstractor = "mlp" }\n'
    )
    target = path.parent / "reuse_out"
    assert main(["run", str(child), "--out", str(target), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert "policy.abstractor: run 'none', asked 'mlp'" in err and "out/none" in err
    assert "point none's policies (or train_from) at a run trained so" in err
    assert not target.exists() or not any(target.rglob("*.json"))


def test_a_kept_run_finds_the_kept_runs_of_the_scenario_it_reuses(tmp_path):
    from mjnav.experiments.scenario import beside

    kept = tmp_path / "results" / "fig2" / "runs" / "mlp"
    kept.mkdir(parents=True)
    out = tmp_path / "results" / "fig3" / "runs"
    out.mkdir(parents=True)
    assert beside(out, "fig2/mlp") == kept
    assert beside(out, "fig2") == kept.parent  # train_from names the whole run
    # beside a live run directory first, as `mjnav run` lays them out
    live = tmp_path / "runs" / "fig3"
    assert beside(live, "fig2/mlp") == tmp_path / "runs" / "fig2" / "mlp"
    (out.parent / "fig2" / "mlp").mkdir(parents=True)
    assert beside(out, "fig2/mlp") == out.parent / "fig2" / "mlp"


@pytest.mark.parametrize(("name", "robots"), [("comm_goal", 2), ("comm_goal_3", 3)])
def test_comm_track_scenarios_hide_the_goal_from_the_listeners(name, robots):
    scenario = load_scenario(name)
    assert [v.name for v in scenario.variants] == ["bits_0", "bits_6", "oracle_message"]
    maze = next(e for e in scenario.evals if e.name == "maze")
    assert maze.episodes == 1000
    assert maze.baselines == ("random", "greedy", "frontier", "oracle_message", "oracle")
    envs = {v.name: scenario.eval_env(v, maze) for v in scenario.variants}
    assert [envs[v].comm_bits for v in envs] == [0, 6, 0]
    for env in envs.values():
        assert env.n_agents == robots and env.goal_seen_by == (0,) and env.observe_position
        assert env.max_steps_factor is not None
    assert envs["bits_0"].goal_known_by == envs["bits_6"].goal_known_by == (0,)
    assert envs["oracle_message"].goal_known_by == tuple(range(robots))
