"""A3C training (Mnih et al. 2016) of independent per-agent policies, as in the paper.

The parent process owns the global models (one ``AgentPolicy`` per agent, in shared
memory) and a ``SharedAdam``; W worker processes (``spawn`` start method, one torch
thread each, ``learners.a3c_worker``) update them asynchronously. The parent

- shows a tqdm bar over decision steps (env copies × steps, all workers);
- logs TensorBoard scalars under ``charts/``, ``losses/`` and ``reward/`` when the
  ``tensorboard`` package is installed (training runs without it);
- evaluates the global models every ``eval_every`` steps on fixed-seed episodes
  (``learners.evaluate``) and appends a row to ``metrics.csv``;
- writes ``checkpoint.pt`` atomically every ``checkpoint_every_s`` seconds and at the
  end; a run directory that holds a checkpoint resumes from it (counters, curve,
  optimizer, RNG);
- watches its workers: one that dies (or reports nothing for ``worker_timeout_s``) is
  restarted, up to ``max_restarts`` times in all; past that, training stops with a
  ``TrainingError`` that names the worker and why. It never waits on a dead worker.

Run directory: ``config.json`` (the ``TrainSpec``), ``checkpoint.pt``, ``metrics.csv``,
``tb/``.
"""

from __future__ import annotations

import copy
import csv
import json
import pickle
import signal
import time
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from multiprocessing import connection as mp_connection
from pathlib import Path
from typing import Any

import numpy as np
import torch
import torch.multiprocessing as mp
from tqdm import tqdm

from learners.a3c_config import A3CConfig, TrainSpec, training_progress
from learners.a3c_worker import worker_main
from learners.batch_eval import evaluate_batch
from learners.checkpoint import load_checkpoint, save_checkpoint
from learners.evaluate import METRICS
from learners.policy import make_policies
from learners.shared_adam import SharedAdam

__all__ = ["A3CConfig", "TrainSpec", "TrainingError", "train"]

CSV_FIELDS = ("step", "agent_steps", "updates", "episodes", "wall_seconds") + tuple(
    f"{m}{suffix}" for m in METRICS for suffix in ("", "_ci95")
)


class TrainingError(RuntimeError):
    """Training cannot go on: a worker kept dying."""


@dataclass
class Counters:
    """Progress of a run; saved in checkpoints and continued on resume."""

    step: int = 0
    updates: int = 0
    episodes: int = 0
    wall_seconds: float = 0.0
    generation: int = 0
    restarts: int = 0


@dataclass
class RunState:
    spec: TrainSpec
    run_dir: Path
    models: torch.nn.ModuleList
    optimizer: torch.optim.Adam
    """A ``SharedAdam`` here; the Ray learner's plain Adam (same state_dict format)."""
    counters: Counters = field(default_factory=Counters)


def build(
    spec: TrainSpec,
    run_dir: Path,
    make_optimizer: Callable[..., torch.optim.Adam] = SharedAdam,
) -> RunState:
    """Global models and optimizer, fresh or from ``run_dir/checkpoint.pt``.

    ``make_optimizer(params, lr=, betas=, eps=)`` builds the optimizer; the Ray backend
    passes a plain Adam whose state_dict has the same format, so runs move between them.
    """
    torch.manual_seed(spec.a3c.seed)  # the parent's seeding block: model initialisation
    models = make_policies(spec.policy)
    models.share_memory()
    cfg = spec.a3c
    optimizer = make_optimizer(models.parameters(), lr=cfg.lr, betas=cfg.betas, eps=cfg.eps)
    state = RunState(spec, run_dir, models, optimizer)
    path = run_dir / "checkpoint.pt"
    if path.exists():
        payload = load_checkpoint(path, spec.to_dict())
        models.load_state_dict(payload["models"])
        optimizer.load_state_dict(payload["optimizer"])
        state.counters = Counters(**payload["counters"])
        state.counters.generation += 1  # resumed workers draw fresh streams
        torch.set_rng_state(payload["rng"]["torch"])
    return state


def save(state: RunState) -> None:
    save_checkpoint(
        state.run_dir / "checkpoint.pt",
        {
            "models": state.models.state_dict(),
            "optimizer": state.optimizer.state_dict(),
            "counters": asdict(state.counters),
            "rng": {"torch": torch.get_rng_state()},
            "config": state.spec.to_dict(),
        },
    )


def evaluate_now(state: RunState) -> dict[str, Any]:
    """Evaluate a snapshot of the global models on fixed-seed grid episodes."""
    spec, c = state.spec, state.counters
    snapshot = copy.deepcopy(state.models).eval()
    threads = torch.get_num_threads()
    torch.set_num_threads(1)  # the workers own the cores; a second thread only contends
    try:
        # All episodes at once on the batch backend: the same mazes and metrics as
        # learners.evaluate, one batched forward per step instead of one per episode.
        results = evaluate_batch(
            snapshot, spec.env, spec.a3c.eval_episodes, seed=spec.a3c.eval_seed,
            greedy=spec.a3c.eval_greedy, generator=torch.Generator().manual_seed(spec.a3c.eval_seed),
        )  # fmt: skip
    finally:
        torch.set_num_threads(threads)
    row: dict[str, Any] = {
        "step": c.step, "agent_steps": c.step * spec.env.n_agents, "updates": c.updates,
        "episodes": c.episodes, "wall_seconds": round(c.wall_seconds, 2),
    }  # fmt: skip
    for name, est in results.items():
        row[name], row[f"{name}_ci95"] = est.mean, est.ci95
    return row


def append_csv(path: Path, row: dict[str, Any]) -> None:
    new = not path.exists()
    with path.open("a", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_FIELDS)
        if new:
            writer.writeheader()
        writer.writerow(row)


def trim_csv(path: Path, step: int) -> None:
    """Drop curve rows written after the checkpoint a run resumes from."""
    if not path.exists():
        return
    with path.open(newline="") as f:
        rows = [r for r in csv.DictReader(f) if int(r["step"]) <= step]
    path.unlink()
    for row in rows:
        append_csv(path, row)


def death_reason(exitcode: int | None, error: str | None) -> str:
    """Why a worker ended: its exception's last line, the signal, or the exit code."""
    if error:
        return error.strip().splitlines()[-1]
    if exitcode is not None and exitcode < 0:
        return f"killed by signal {signal.Signals(-exitcode).name}"
    return f"exit code {exitcode}"


class Supervisor:
    """Starts, watches and restarts the worker processes."""

    def __init__(self, state: RunState):
        self.state = state
        self.ctx = mp.get_context("spawn")
        # Written by the parent only, read by the workers: no locks a killed worker could hold.
        self.steps = self.ctx.Value("q", state.counters.step, lock=False)
        self.stop = self.ctx.Value("b", 0, lock=False)
        c = state.counters  # the fraction of the budget spent, for the schedules
        spent = training_progress(state.spec.a3c, c.step, c.wall_seconds)
        self.progress = self.ctx.Value("d", spent, lock=False)
        self.conns: dict[int, Any] = {}
        self.procs: dict[int, Any] = {}
        self.last_seen: dict[int, float] = {}
        self.errors: dict[int, str] = {}

    def start(self, rank: int) -> None:
        c, spec = self.state.counters, self.state.spec
        entropy = [spec.a3c.seed, rank, c.generation, c.restarts]
        seed = int(np.random.SeedSequence(entropy).generate_state(1)[0])
        reader, writer = self.ctx.Pipe(duplex=False)
        proc = self.ctx.Process(
            target=worker_main, name=f"a3c-worker-{rank}", daemon=True,
            args=(rank, seed, spec, self.state.models, self.state.optimizer, self.steps,
                  self.stop, writer, self.progress),
        )  # fmt: skip
        proc.start()
        writer.close()  # the parent keeps the reading end only
        if rank in self.conns:
            self.conns[rank].close()
        self.conns[rank] = reader
        self.procs[rank] = proc
        self.last_seen[rank] = time.monotonic()

    def receive(self, timeout: float) -> list[tuple[str, int, Any]]:
        """Reports waiting on any worker's pipe (none after ``timeout`` seconds)."""
        by_conn = {conn: rank for rank, conn in self.conns.items()}
        messages = []
        for conn in mp_connection.wait(list(by_conn), timeout=timeout):
            try:
                messages.append(conn.recv())
            except (EOFError, OSError, pickle.UnpicklingError):
                # The worker is gone (perhaps mid-write); check() will notice and restart it.
                conn.close()
                self.conns.pop(by_conn[conn], None)
        return messages

    def heard(self, rank: int) -> None:
        self.last_seen[rank] = time.monotonic()

    def check(self) -> None:
        """Restart dead or hung workers, or raise ``TrainingError`` past ``max_restarts``."""
        cfg = self.state.spec.a3c
        for rank, proc in list(self.procs.items()):
            silent = time.monotonic() - self.last_seen[rank]
            if proc.is_alive() and silent <= cfg.worker_timeout_s:
                continue
            if not proc.is_alive() and proc.exitcode == 0:
                continue  # finished its share of the budget
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)
                why = f"no report for {silent:.0f} s (hung); killed"
            else:
                why = death_reason(proc.exitcode, self.errors.pop(rank, None))
            c = self.state.counters
            if c.restarts >= cfg.max_restarts:
                detail = self.errors.get(rank, "")
                raise TrainingError(
                    f"worker {rank} died ({why}) after {c.restarts} restart(s) of "
                    f"max_restarts={cfg.max_restarts}; training stopped"
                    + (f"\n{detail}" if detail else "")
                )
            c.restarts += 1
            tqdm.write(
                f"worker {rank} died ({why}); restarting it ({c.restarts}/{cfg.max_restarts})"
            )
            self.start(rank)

    def running(self) -> bool:
        return any(p.is_alive() for p in self.procs.values())

    def shutdown(self) -> None:
        self.stop.value = 1
        deadline = time.monotonic() + 10.0
        for proc in self.procs.values():
            proc.join(timeout=max(0.1, deadline - time.monotonic()))
            if proc.is_alive():
                proc.kill()
                proc.join(timeout=5)


def train(
    spec: TrainSpec,
    run_dir: str | Path,
    quiet: bool = False,
    on_update: Callable[[Supervisor], None] | None = None,
) -> dict[str, Any]:
    """Train (or resume) in ``run_dir``; returns the last evaluation row.

    ``on_update`` is called with the supervisor after every update the parent receives
    (a hook for tests and tools: it can, e.g., kill a worker).
    """
    run_dir = Path(run_dir)
    run_dir.mkdir(parents=True, exist_ok=True)
    state = build(spec, run_dir)
    (run_dir / "config.json").write_text(json.dumps(spec.to_dict(), indent=2) + "\n")
    trim_csv(run_dir / "metrics.csv", state.counters.step)
    writer = tensorboard_writer(run_dir / "tb")
    sup = Supervisor(state)
    try:
        for rank in range(spec.a3c.workers):
            sup.start(rank)
        return supervise(state, sup, writer, quiet, on_update)
    finally:
        sup.shutdown()
        if writer is not None:
            writer.close()


def supervise(
    state: RunState, sup: Supervisor, writer: Any, quiet: bool,
    on_update: Callable[[Supervisor], None] | None,
) -> dict[str, Any]:  # fmt: skip
    """The parent's loop: read reports, log, evaluate, checkpoint, watch the workers."""
    c, cfg = state.counters, state.spec.a3c
    bar = tqdm(total=cfg.total_steps, initial=c.step, unit="step", disable=quiet, desc="a3c")
    start, base_wall, last_ckpt = time.monotonic(), c.wall_seconds, time.monotonic()
    next_eval = (c.step // cfg.eval_every + 1) * cfg.eval_every
    window: list[dict[str, float]] = []
    row: dict[str, Any] = {}
    deadline = None if cfg.minutes is None else cfg.minutes * 60.0
    while c.step < cfg.total_steps:
        if deadline is not None and base_wall + time.monotonic() - start >= deadline:
            sup.stop.value = 1  # the wall-clock budget is spent: workers finish their update
            break
        messages = sup.receive(timeout=0.5)
        for kind, rank, payload in messages:
            sup.heard(rank)
            if kind == "error":
                sup.errors[rank] = payload
                continue
            c.updates, c.step = c.updates + payload.get("updates", 1), c.step + payload["steps"]
            sup.steps.value = c.step  # what the workers read to stop on budget
            c.episodes += len(payload["episodes"])
            c.wall_seconds = base_wall + time.monotonic() - start
            sup.progress.value = training_progress(cfg, c.step, c.wall_seconds)
            bar.update(payload["steps"])
            window = (window + payload["episodes"])[-100:]
            log_update(writer, state, payload["losses"], window)
            if on_update is not None:
                on_update(sup)
            if c.step >= next_eval:
                next_eval = (c.step // cfg.eval_every + 1) * cfg.eval_every
                row = record_evaluation(state, writer, bar)
            if time.monotonic() - last_ckpt > cfg.checkpoint_every_s:
                save(state)
                last_ckpt = time.monotonic()
        sup.check()
        if not messages and not sup.running() and c.step >= cfg.total_steps:
            break
    bar.close()
    c.wall_seconds = base_wall + time.monotonic() - start
    if row.get("step") != c.step:
        row = record_evaluation(state, writer, None)
    save(state)
    return row


def record_evaluation(state: RunState, writer: Any, bar: Any) -> dict[str, Any]:
    row = evaluate_now(state)
    append_csv(state.run_dir / "metrics.csv", row)
    if writer is not None:
        for m in METRICS:
            writer.add_scalar(
                f"{'reward' if m == 'reward' else 'charts'}/eval_{m}", row[m], row["step"]
            )
    if bar is not None:
        bar.set_postfix(success=f"{row['team_success']:.2f}", spl=f"{row['spl']:.2f}")
    return row


def tensorboard_writer(path: Path) -> Any:
    try:
        from torch.utils.tensorboard import SummaryWriter
    except ImportError:  # optional: without tensorboard the CSV still has the curve
        return None
    return SummaryWriter(str(path))


def log_update(writer: Any, state: RunState, losses: dict[str, float], window: list) -> None:
    if writer is None:
        return
    c, n_agents = state.counters, state.spec.env.n_agents
    for key, value in losses.items():
        writer.add_scalar(f"losses/{key}", value, c.step)
    rate = c.step / max(c.wall_seconds, 1e-9)
    writer.add_scalar("charts/steps_per_second", rate, c.step)
    writer.add_scalar("charts/agent_steps_per_second", rate * n_agents, c.step)
    if window:
        writer.add_scalar(
            "reward/episode_reward", float(np.mean([e["reward"] for e in window])), c.step
        )
        for key in ("team_success", "timeout", "spl", "episode_length"):
            writer.add_scalar(f"charts/{key}", float(np.mean([e[key] for e in window])), c.step)
