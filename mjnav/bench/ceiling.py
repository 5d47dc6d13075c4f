"""The training loop's arithmetic ceiling: multiply-adds per agent-step against this machine's GEMM rate.

For each policy of ``mjnav bench train`` (``--only`` picks): the multiply-adds of one
agent-step's forward pass, counted by ``torch.utils.flop_counter.FlopCounterMode`` over
the team's forward on ``--copies`` env copies (the MLP abstractor on its torch path,
which does the arithmetic of its fused kernels); the backward counted as twice the
forward (each product has two in the backward: the input's gradient and the weight's);
and this machine's single-thread float32 matrix-product rate, measured in the same run
at the shape of the R-GCN's aggregation over ``--copies`` × agents views (the policy's
largest product). The ceiling, ``workers × rate / (3 × forward multiply-adds)``, is what
the training loop would reach if every worker's core did nothing but the policy's
matrix products at that rate: no env, no elementwise operation, no sampling, no Python.
``mjnav bench train`` measures the loop itself.

    mjnav bench ceiling [--only NAME] [--copies 128] [--workers 2]
"""

from __future__ import annotations

import argparse
import time

import torch
from torch.utils.flop_counter import FlopCounterMode

from learners.networks.abstractors import MLPAbstractor
from learners.networks.policy import make_policies
from learners.networks.team import team_step
from learners.training.config import TrainSpec
from mjnav.bench.train import Case, cases
from mjnav.envs.vector import make_batch_env
from mjnav.world.config import NavConfig


def _addmm_flops(
    bias: torch.Size, a: torch.Size, b: torch.Size, *args: object, **kwargs: object
) -> int:
    """FLOPs of ``bias.addmm_(a, b)`` (2 per multiply-add), from the operands' shapes."""
    return 2 * a[0] * a[1] * b[1]


@torch.no_grad()
def forward_macs(case: Case, copies: int) -> float:
    """Multiply-adds of one agent-step's forward pass of the case's team (sampled mode)."""
    config = NavConfig.from_dict(case.env)
    spec = TrainSpec.build(config, case.policy, case.train)
    env = make_batch_env(config, copies)
    obs = env.reset(0)
    torch.manual_seed(0)
    policies = make_policies(spec.policy)
    for module in policies.modules():
        if isinstance(module, MLPAbstractor):
            module.fused = False  # the torch path: the counter sees every product
    hidden = [p.initial_state(copies) for p in policies]
    # the in-place accumulation of the shared-graph layers is not in torch's table
    counter = FlopCounterMode(display=False, custom_mapping={torch.ops.aten.addmm_: _addmm_flops})
    with counter:
        team_step(policies, obs, hidden, None, config.size)
    return counter.get_total_flops() / 2 / (copies * config.n_agents)


def gemm_rate(views: int, hidden: int = 16, nodes: int = 49, bases: int = 2) -> float:
    """Multiply-adds/s of one thread's (N, B·N) × (B·N, views·hidden) float32 product."""
    threads = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        a = torch.randn(nodes, bases * nodes)
        b = torch.randn(bases * nodes, views * hidden)
        out = torch.empty(nodes, views * hidden)
        for _ in range(10):
            torch.mm(a, b, out=out)
        best = float("inf")
        for _ in range(5):
            calls, start = 0, time.perf_counter()
            while calls < 10 or time.perf_counter() - start < 0.2:
                torch.mm(a, b, out=out)
                calls += 1
            best = min(best, (time.perf_counter() - start) / calls)
    finally:
        torch.set_num_threads(threads)
    return a.shape[0] * a.shape[1] * b.shape[1] / best


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="mjnav bench ceiling", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--only", help="run only the cases whose name contains this text")
    parser.add_argument("--copies", type=int, default=128, help="env copies per forward")
    parser.add_argument("--workers", type=int, default=2, help="cores the loop's workers use")
    args = parser.parse_args(argv)
    if args.copies < 1 or args.workers < 1:
        parser.error(f"--copies {args.copies} / --workers {args.workers}: expected ≥ 1 each")
    chosen = [
        case
        for case in cases()
        if (not args.only or args.only in case.name) and "ppo" not in case.train.values()
    ]
    if not chosen:
        names = "; ".join(case.name for case in cases())
        parser.error(f"--only {args.only!r} matches no case; the cases are: {names}")
    agents = {NavConfig.from_dict(case.env).n_agents for case in chosen}
    rate = gemm_rate(args.copies * max(agents))
    print(
        f"one thread's float32 product at the aggregation shape, {args.copies} copies: "
        f"{rate / 1e9:.1f} G multiply-adds/s; ceiling = {args.workers} workers × that rate "
        "/ (3 × forward)"
    )
    print(f"{'policy':<34} {'forward MACs':>13} {'fwd+bwd MACs':>13} {'ceiling':>12}")
    for case in chosen:
        macs = forward_macs(case, args.copies)
        ceiling = args.workers * rate / (3 * macs)
        print(f"{case.name:<34} {macs:>13,.0f} {3 * macs:>13,.0f} {ceiling:>12,.0f}", flush=True)
    print("(multiply-adds per agent-step; ceiling in agent-steps/s)")


if __name__ == "__main__":
    main()
