"""Where a training step's time goes: one worker's rollout and backward, in one thread.

For each policy of ``mjnav bench train`` (``--only`` picks), at each batch size
(``--copies``: env copies of the worker), the rate of ``learners.training.worker``'s
``rollout_gradients`` (a ``t_max``-step rollout with gradients kept, its loss and the
backward pass, the part of an A3C update that is not the shared optimiser) in agent-steps
per second on one thread; then ``torch.profiler``'s table of the operators that took the
most time over a few more rollouts at the first batch size. The whole loop with every
worker is ``mjnav bench train``.

With ``--perception``, the graph encoder alone (the R-GCN stack, the abstractor, the
post layer and the readout, ``learners.networks.policy.GraphEncoder``) on views of the
paper's setting, in views per second on one thread: forward and backward at the
``--batches`` sizes (a batched update's passes), forward without gradients at
``--acting`` (a rollout's acting pass); then the operator table of the first batch's
forward and backward.

    mjnav bench profile --only "mlp, 6 bits" --copies 32,64,128 [--rollouts 5] [--rows 25]
    mjnav bench profile --perception --only "6 bits" [--batches 512,2048] [--acting 128]

``--retain-memory`` first keeps freed memory in the process
(``learners.training.allocator.retain_freed_memory``), as a worker that calls it does.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Callable

import numpy as np
import torch
from torch.profiler import ProfilerActivity, profile

from learners.networks.policy import GraphEncoder, PolicyConfig
from learners.training.allocator import retain_freed_memory
from learners.training.config import TrainSpec
from learners.training.worker import rollout_gradients, start_worker
from mjnav.bench.train import Case, cases
from mjnav.envs.vector import make_batch_env
from mjnav.world.config import NavConfig
from mjnav.world.graph import node_features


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


def view_features(case: Case, views: int, seed: int = 0) -> torch.Tensor:
    """(views, N, F) node features of views the batch env shows after random moves."""
    config = NavConfig.from_dict(case.env)
    copies = max(1, -(-views // config.n_agents))
    env = make_batch_env(config, copies)
    obs = env.reset(seed)
    rng = np.random.default_rng(seed)
    shape = (copies, config.n_agents)
    for _ in range(8):  # move off the start cells so the views differ
        bits = rng.integers(0, 2, (*shape, config.comm_bits)) if config.comm_bits else None
        obs = env.step(rng.integers(0, 4, shape), bits).obs
    tiles = np.asarray(obs.tiles).reshape(-1, *obs.tiles.shape[2:])[:views]
    if hasattr(env, "close"):
        env.close()
    return torch.from_numpy(node_features(tiles))


def perception_of(case: Case) -> GraphEncoder:
    """The case's graph encoder, in training mode (sampled abstraction), seeded."""
    torch.manual_seed(0)
    spec = TrainSpec.build(NavConfig.from_dict(case.env), case.policy, case.train)
    config: PolicyConfig = spec.policy
    return GraphEncoder(config).train()


def timed(step: Callable[[], None], seconds: float) -> float:
    """Seconds per call of ``step``: the best mean over three windows of ``seconds / 3``."""
    step()  # numba compiles (or loads) its kernels on the first call
    best = float("inf")
    for _ in range(3):
        calls, start = 0, time.perf_counter()
        while calls < 2 or time.perf_counter() - start < seconds / 3:
            step()
            calls += 1
        best = min(best, (time.perf_counter() - start) / calls)
    return best


def perception_steps(
    encoder: GraphEncoder, features: torch.Tensor
) -> tuple[Callable[[], None], Callable[[], None]]:
    """A forward-and-backward step and a no-gradient forward step on ``features``."""
    weight = torch.randn(encoder.out_channels, generator=torch.Generator().manual_seed(1))

    def train_step() -> None:
        readout, loss = encoder(features)
        (readout @ weight).sum().add(loss).backward()

    def act_step() -> None:
        with torch.no_grad():
            encoder(features)

    return train_step, act_step


def perception_report(
    case: Case, batches: list[int], acting: int, seconds: float, rows: int
) -> None:
    """Views/s of the case's graph encoder by batch, and the first batch's operators."""
    encoder = perception_of(case)
    features = view_features(case, max(*batches, acting))
    for batch in batches:
        train_step, _ = perception_steps(encoder, features[:batch])
        rate = batch / timed(train_step, seconds)
        print(f"  forward + backward, {batch:>5} views: {rate:>10,.0f} views/s", flush=True)
    _, act_step = perception_steps(encoder, features[:acting])
    rate = acting / timed(act_step, seconds)
    print(f"  forward, no grad,   {acting:>5} views: {rate:>10,.0f} views/s", flush=True)
    if rows:
        train_step, _ = perception_steps(encoder, features[: batches[0]])
        train_step()
        with profile(activities=[ProfilerActivity.CPU]) as prof:
            for _ in range(3):
                train_step()
        print(prof.key_averages().table(sort_by="self_cpu_time_total", row_limit=rows))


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
    parser.add_argument(
        "--perception", action="store_true", help="time the graph encoder alone (views/s)"
    )
    parser.add_argument(
        "--batches", type=_copies, default=[512, 2048], help="--perception: views per backward"
    )
    parser.add_argument(
        "--acting", type=int, default=128, help="--perception: views per no-grad forward"
    )
    parser.add_argument(
        "--seconds", type=float, default=6.0, help="--perception: seconds per measurement"
    )
    parser.add_argument(
        "--retain-memory",
        action="store_true",
        help="keep freed memory in the process (learners.training.allocator) before timing",
    )
    args = parser.parse_args(argv)
    if args.rollouts < 1 or args.rows < 0:
        parser.error(f"--rollouts {args.rollouts} / --rows {args.rows}: expected ≥ 1 and ≥ 0")
    if args.acting < 1 or not args.seconds > 0:
        parser.error(f"--acting {args.acting} / --seconds {args.seconds}: expected ≥ 1 and > 0")
    # A3C's rollout and backward: the PPO rows of bench train update otherwise
    profiled = [case for case in cases() if case.train.get("algorithm", "a3c") == "a3c"]
    chosen = [case for case in profiled if not args.only or args.only in case.name]
    if args.perception:
        chosen = [case for case in chosen if case.policy.get("encoder", "rgcn") == "rgcn"]
    if not chosen:
        names = "; ".join(case.name for case in profiled)
        parser.error(f"--only {args.only!r} matches no case; the cases are: {names}")
    if args.retain_memory and not retain_freed_memory():
        print("--retain-memory: this C library has no glibc mallopt; timing as it is")
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        for case in chosen:
            if args.perception:
                print(f"{case.name}: graph encoder on one thread")
                perception_report(case, args.batches, args.acting, args.seconds, args.rows)
                continue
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
