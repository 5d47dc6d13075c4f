"""Benchmarks: the figures ``mjnav bench TARGET`` prints (throughput, calibration).

Each module has a ``main(argv)``; ``BENCHMARKS`` names them, in ``--help`` order.
"""

from __future__ import annotations

#: target name → (module under mjnav.bench, what it measures)
BENCHMARKS: dict[str, tuple[str, str]] = {
    "grid": ("grid", "PettingZoo env, batch at B=1/64/1024, MiniGrid beside"),
    "physics": ("physics", "MuJoCo decision steps/s beside the bare loop and Memory Maze"),
    "rgcn": ("rgcn", "dense R-GCN against PyG's RGCNConv"),
    "baselines": ("baselines", "1,000-episode calibration of the baseline policies"),
    "train": ("train", "agent-steps/s of the whole training loop beside env-only and forward-only"),
    "profile": (
        "profile",
        "one worker's rollout and backward by batch size, and its operator profile",
    ),
    "ceiling": (
        "ceiling",
        "multiply-adds per agent-step against this machine's matrix-product rate",
    ),
    "signal": ("signal", "whether the message learner learns a one-step signalling game"),
}
