"""Training throughput: agent-steps/s of the whole training loop beside env-only and forward-only.

For each policy (the paper's 8-layer R-GCN with no / MLP / RGAE abstraction, with 0 and
6 message bits, the flat encoder, and the quickstart's policy, under A3C; four of them
under PPO too) one run of ``learners.training.a3c.train`` on the
paper's setting (15×15, density 0.15, 2 agents, 7×7 view, 1024 steps; quickstart: its
own 9×9 setting) with every worker: acting, learning and the parent's bookkeeping. The
rate is taken from the moment every worker has reported once to the last update, so
process start-up is not in it. Beside it, in the same run: the batch env alone with random
moves (one process), and the team's forward pass alone (no gradients, one thread).

    mjnav bench train [--seconds 30] [--backend grid|mujoco] [--only NAME]
                      [--copies 128 --t-max 4]
    mjnav bench train -- --seconds 30
"""

from __future__ import annotations

import argparse
import contextlib
import io
import tempfile
import time
from dataclasses import dataclass, replace
from typing import Any

import numpy as np
import torch

from learners.networks.policy import make_policies
from learners.networks.team import team_step
from learners.training.a3c import train
from learners.training.config import TrainSpec
from mjnav.envs.registry import BACKENDS
from mjnav.envs.vector import make_batch_env
from mjnav.experiments.scenario import find_scenario, load_scenario
from mjnav.physics.config import PRESETS
from mjnav.world.config import NavConfig
from mjnav.world.maze import N_MOVES

PAPER_ENV = {"size": 15, "density": 0.15, "n_agents": 2, "view": 7, "max_steps": 1024}
#: The PPO rows' update (``learners.training.ppo``): 64 copies × 32 steps, 4 epochs of 4
#: minibatches.
PPO_TRAIN = {"algorithm": "ppo", "epochs": 4, "minibatches": 4, "t_max": 32, "envs_per_worker": 64}


@dataclass(frozen=True)
class Case:
    name: str
    env: dict[str, Any]
    policy: dict[str, Any]
    train: dict[str, Any]


def cases() -> list[Case]:
    """The paper's policy (from the learning_target scenario) × abstractors × bits, and
    the quickstart's, each with its scenario's [train] table."""
    paper = load_scenario(find_scenario("learning_target"))
    quick = load_scenario(find_scenario("quickstart"))
    out = []
    for abstractor in ("none", "mlp", "rgae"):
        for bits in (0, 6):
            out.append(
                Case(
                    f"paper 8 layers, {abstractor}, {bits} bits",
                    {**PAPER_ENV, "comm_bits": bits},
                    {**paper.policy, "abstractor": abstractor},
                    dict(paper.train),
                )
            )
    flat = {**paper.policy, "encoder": "flat", "abstractor": "none"}
    out.append(
        Case("paper flat encoder, 6 bits", {**PAPER_ENV, "comm_bits": 6}, flat, dict(paper.train))
    )
    out.append(
        Case("quickstart policy (9×9)", dict(quick.env), dict(quick.policy), dict(quick.train))
    )
    # The same policies under PPO (several clipped updates per sample: fewer agent-steps
    # a second, more learning per step)
    for case in [out[3], out[1], out[6], out[7]]:
        out.append(Case(f"{case.name}, ppo", case.env, case.policy, {**case.train, **PPO_TRAIN}))
    return out


def loop_rate(
    case: Case, seconds: float, backend: str, physics: dict | None = None
) -> tuple[float, int]:
    """Agent-steps/s of the whole training loop and the worker count."""
    train_table = {
        **case.train,
        "minutes": seconds / 60.0,
        "total_steps": 10**9,
        "eval_every": 10**9,
        "eval_episodes": 1,
        "checkpoint_every_s": 1e9,
    }
    spec = TrainSpec.build(
        NavConfig.from_dict(case.env), case.policy, train_table, backend, physics
    )
    marks: list[tuple[float, int]] = []

    def on_update(sup: Any) -> None:
        marks.append((time.monotonic(), sup.state.counters.step))

    # The cap is the bench's clock, not a budget cut short: its stop line is not shown.
    with tempfile.TemporaryDirectory() as tmp, contextlib.redirect_stdout(io.StringIO()):
        train(spec, tmp, quiet=True, on_update=on_update)
    # From the moment every worker has reported once: the workers start together, so
    # their first updates arrive together and a window opened at the very first one
    # would count the others' steps in almost no time.
    first = spec.a3c.workers - 1
    if len(marks) < first + 2:
        return float("nan"), spec.a3c.workers
    (t0, s0), (t1, s1) = marks[first], marks[-1]
    return (s1 - s0) * spec.env.n_agents / max(t1 - t0, 1e-9), spec.a3c.workers


def env_rate(case: Case, seconds: float, backend: str, physics: dict | None = None) -> float:
    """Agent-steps/s of the batch env alone (random moves and bits, one process)."""
    config = NavConfig.from_dict(case.env)
    copies = case.train.get("envs_per_worker", 32)
    env = make_batch_env(config, copies, backend, physics)
    env.reset(0)
    rng = np.random.default_rng(0)
    bits = config.comm_bits
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        moves = rng.integers(0, N_MOVES, (copies, config.n_agents))
        messages = rng.integers(0, 2, (copies, config.n_agents, bits)) if bits else None
        env.step(moves, messages)
        steps += copies
    if hasattr(env, "close"):
        env.close()
    return steps * config.n_agents / (time.perf_counter() - start)


@torch.no_grad()
def forward_rate(case: Case, seconds: float) -> float:
    """Agent-steps/s of the team's forward pass alone (one thread, batch of env copies)."""
    config = NavConfig.from_dict(case.env)
    spec = TrainSpec.build(config, case.policy, case.train)
    copies = spec.a3c.envs_per_worker
    env = make_batch_env(config, copies)
    obs = env.reset(0)
    policies = make_policies(spec.policy)
    hidden = [p.initial_state(copies) for p in policies]
    team_step(policies, obs, hidden, None, config.size)  # warm-up: numba loads its kernels
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        outputs = team_step(policies, obs, hidden, None, config.size)
        hidden = [o.hidden for o in outputs]
        steps += copies
    return steps * config.n_agents / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(prog="mjnav bench train", description=__doc__.splitlines()[0])
    parser.add_argument("--seconds", type=float, default=30.0, help="training time per policy")
    parser.add_argument("--backend", choices=tuple(BACKENDS), default="grid")
    parser.add_argument("--only", help="run only the cases whose name contains this text")
    parser.add_argument(
        "--preset",
        choices=tuple(PRESETS),
        help="MuJoCo only: the camera-realism preset of the physics backend",
    )
    parser.add_argument(
        "--copies",
        type=int,
        help="env copies per worker for every case (default: each case's own [train] table)",
    )
    parser.add_argument(
        "--t-max", type=int, help="decision steps per rollout for every case (default: its own)"
    )
    args = parser.parse_args(argv)
    for flag, value in (("--copies", args.copies), ("--t-max", args.t_max)):
        if value is not None and value < 1:
            parser.error(f"{flag} {value} is invalid: expected a positive integer")
    if args.preset and args.backend != "mujoco":
        parser.error(f"--preset needs --backend mujoco, got --backend {args.backend}")
    physics = {"preset": args.preset} if args.preset else None
    chosen = [case for case in cases() if not args.only or args.only in case.name]
    override = {"envs_per_worker": args.copies, "t_max": args.t_max}
    override = {key: value for key, value in override.items() if value is not None}
    chosen = [replace(case, train={**case.train, **override}) for case in chosen]
    if not chosen:
        names = "; ".join(case.name for case in cases())
        parser.error(f"--only {args.only!r} matches no case; the cases are: {names}")
    for case in chosen:  # a batch the case's trainer refuses, before anything trains
        try:
            TrainSpec.build(NavConfig.from_dict(case.env), case.policy, case.train)
        except ValueError as exc:
            parser.error(f"{case.name}: {exc}")
    threads = torch.get_num_threads()
    where = args.backend + (f" ({args.preset} preset)" if args.preset else "")
    print(
        f"training throughput, {where} backend, {args.seconds:.0f} s of training per "
        f"policy; env and forward rates on one process / one thread"
        + "".join(f", {key} = {value}" for key, value in override.items())
    )
    print(f"{'policy':<34} {'workers':>7} {'train loop':>12} {'env only':>12} {'forward only':>13}")
    for case in chosen:
        rate, workers = loop_rate(case, args.seconds, args.backend, physics)
        torch.set_num_threads(1)
        env = env_rate(case, min(3.0, args.seconds), args.backend, physics)
        forward = forward_rate(case, min(3.0, args.seconds))
        torch.set_num_threads(threads)
        print(
            f"{case.name:<34} {workers:>7} {rate:>12,.0f} {env:>12,.0f} {forward:>13,.0f}",
            flush=True,
        )
    print("(agent-steps/s = decision steps × agents; the train loop counts every worker)")


if __name__ == "__main__":
    main()
