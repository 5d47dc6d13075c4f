"""Where a training step's time goes: one worker's rollout and backward, in one thread.

For each policy of ``mjnav bench train`` (``--only`` picks), at each batch size
(``--copies``: env copies of the worker), the rate of ``learners.training.worker``'s
``rollout_gradients`` (a ``t_max``-step rollout with gradients kept, its loss and the
backward pass, the part of an A3C update that is not the shared optimiser) in agent-steps
per second on one thread; then ``torch.profiler``'s table of the operators that took the
most time over a few more rollouts at the first batch size. The whole loop with every
worker is ``mjnav bench train``.

    mjnav bench profile --only "mlp, 6 bits" --copies 32,64,128 [--rollouts 5] [--rows 25]
"""

from __future__ import annotations

import argparse
import time

import torch
from torch.profiler import ProfilerActivity, profile

from learners.training.config import TrainSpec
from learners.training.worker import rollout_gradients, start_worker
from mjnav.bench.train import Case, cases
from mjnav.world.config import NavConfig


def spec_of(case: Case, copies: int) -> TrainSpec:
    """The case's training spec with ``copies`` env copies per worker."""
    train = {**case.train, "envs_per_worker": copies}
    return TrainSpec.build(NavConfig.from_dict(case.env), case.policy, train)


def step_rate(case: Case, copies: int, rollouts: int) -> float:
    """Agent-steps/s of ``rollout_gradients`` on one thread, after two warm-up rollouts."""
    spec = spec_of(case, copies)
    env, local, state = start_worker(spec, 0)
    for _ in range(2):  # numba compiles its kernels on the first call
        rollout_gradients(local, env, state, spec)
    start = time.perf_counter()
    for _ in range(rollouts):
        rollout_gradients(local, env, state, spec)
    elapsed = time.perf_counter() - start
    if hasattr(env, "close"):
        env.close()
    return rollouts * spec.a3c.t_max * env.num_envs * spec.env.n_agents / elapsed


def operator_table(case: Case, copies: int, rollouts: int, rows: int) -> str:
    """``torch.profiler``'s operators by self CPU time over ``rollouts`` rollouts."""
    spec = spec_of(case, copies)
    env, local, state = start_worker(spec, 0)
    rollout_gradients(local, env, state, spec)
    with profile(activities=[ProfilerActivity.CPU]) as prof:
        for _ in range(rollouts):
            rollout_gradients(local, env, state, spec)
    if hasattr(env, "close"):
        env.close()
    return prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=rows)


def _copies(text: str) -> list[int]:
    try:
        values = [int(x) for x in text.split(",")]
    except ValueError:
        values = []
    if not values or min(values) < 1:
        raise argparse.ArgumentTypeError(
            f"{text!r} is invalid: expected positive integers separated by commas, e.g. 32,64"
        )
    return values


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="mjnav bench profile", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--only", help="run only the cases whose name contains this text")
    parser.add_argument(
        "--copies", type=_copies, default=[32], help="env copies per worker, e.g. 32,64,128"
    )
    parser.add_argument("--rollouts", type=int, default=10, help="timed rollouts per size")
    parser.add_argument("--rows", type=int, default=25, help="operators in the profile table")
    args = parser.parse_args(argv)
    if args.rollouts < 1 or args.rows < 0:
        parser.error(f"--rollouts {args.rollouts} / --rows {args.rows}: expected ≥ 1 and ≥ 0")
    chosen = [case for case in cases() if not args.only or args.only in case.name]
    if not chosen:
        names = "; ".join(case.name for case in cases())
        parser.error(f"--only {args.only!r} matches no case; the cases are: {names}")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for case in chosen:
            print(f"{case.name}: rollout and backward on one thread (agent-steps/s)")
            for copies in args.copies:
                rate = step_rate(case, copies, args.rollouts)
                print(f"  {copies:>5} copies: {rate:>10,.0f}", flush=True)
            if args.rows:
                print(operator_table(case, args.copies[0], max(1, args.rollouts // 2), args.rows))
    finally:
        torch.set_num_threads(threads)


if __name__ == "__main__":
    main()
