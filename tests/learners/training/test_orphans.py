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


def children(pid: int) -> list[int]:
    out = subprocess.run(["pgrep", "-P", str(pid)], capture_output=True, text=True).stdout
    return [int(p) for p in out.split()]


def alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    status = Path(f"/proc/{pid}/status")
    return not (status.exists() and "State:\tZ" in status.read_text())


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
            workers = [
                p
                for p in children(proc.pid)
                if "spawn_main" in Path(f"/proc/{p}/cmdline").read_text()
            ]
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
