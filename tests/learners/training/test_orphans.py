"""Workers do not outlive a trainer that was killed."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

SCRIPT = """
import sys
from learners.training.a3c import train
from learners.training.config import TrainSpec
from mjnav.world.config import NavConfig

if __name__ == "__main__":
    spec = TrainSpec.build(NavConfig(size=7, max_steps=20),
        {"abstractor": "none", "encoder_layers": 1, "hidden": 8, "core_size": 16, "head_hidden": 16},
        {"workers": 1, "envs_per_worker": 2, "t_max": 5, "total_steps": 10**9, "eval_every": 10**8})
    train(spec, sys.argv[1], quiet=True)
"""


def spawned_children(pid: int) -> list[int]:
    """The children of ``pid`` started by multiprocessing's spawn, from /proc (a child may
    end while it is read: it is then none of them)."""
    found = []
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            parent = int(stat.read_text().rsplit(")", 1)[1].split()[1])  # field 4
            if parent == pid and "spawn_main" in (stat.parent / "cmdline").read_text():
                found.append(int(stat.parent.name))
        except (OSError, IndexError, ValueError):
            continue
    return found


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
        return "State:\tZ" not in Path(f"/proc/{pid}/status").read_text()
    except (ProcessLookupError, FileNotFoundError):
        return False


def test_workers_exit_when_the_trainer_is_killed(tmp_path):
    script = tmp_path / "trainer.py"
    script.write_text(SCRIPT)
    proc = subprocess.Popen([sys.executable, str(script), str(tmp_path / "run")])
    try:
        workers: list[int] = []
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not workers:
            time.sleep(0.5)
            # the spawn start method adds a resource tracker; the worker is the busy child
            workers = spawned_children(proc.pid)
        assert workers, "the worker never started"
        time.sleep(3)  # let it train
        proc.send_signal(signal.SIGKILL)
        proc.wait()
        deadline = time.monotonic() + 30
        while time.monotonic() < deadline and any(alive(w) for w in workers):
            time.sleep(0.5)
        assert not any(alive(w) for w in workers), "a worker outlived its trainer"
    finally:
        if proc.poll() is None:
            proc.kill()
