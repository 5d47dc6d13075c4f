"""``mjnav rollout``: seeded episodes of a baseline policy, printing the paper's metrics."""

from __future__ import annotations

import argparse
import json
import time

import numpy as np
from tqdm import tqdm

import mjnav
from learners.baselines import BASELINES, make_baseline
from learners.evaluate import evaluate, to_json, write_json
from mjnav.errors import UserError

NAME = "rollout"
HELP = "Run seeded episodes of a baseline policy (random, greedy, frontier, oracle) and print its metrics."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--policy", default="frontier", choices=sorted(BASELINES))
    parser.add_argument("--backend", default="grid", help="env backend (default: grid)")
    parser.add_argument("--episodes", type=int, default=100, help="episodes (default: 100)")
    parser.add_argument("--seed", type=int, default=0, help="episode k uses seed+k (default: 0)")
    parser.add_argument(
        "--density", type=float, default=0.15, help="clutter density (default: 0.15)"
    )
    parser.add_argument("--size", type=int, default=15, help="maze side in cells (default: 15)")
    parser.add_argument("--agents", type=int, default=2, help="number of robots (default: 2)")
    parser.add_argument("--max-steps", type=int, default=1024, help="episode limit (default: 1024)")
    parser.add_argument("--json", metavar="PATH", help="also write the metrics as JSON")


def run(args: argparse.Namespace) -> int:
    if args.episodes < 1:
        raise UserError(f"--episodes must be at least 1, got {args.episodes}")
    env = mjnav.parallel_env(
        args.backend,
        size=args.size,
        density=args.density,
        n_agents=args.agents,
        max_steps=args.max_steps,
    )
    policy = make_baseline(
        args.policy, env.possible_agents, env.config.comm_bits, np.random.default_rng(args.seed)
    )
    start = time.perf_counter()
    bar = lambda it: tqdm(it, total=args.episodes, desc=f"{args.policy}", unit="ep", leave=False)  # noqa: E731
    results = evaluate(env, policy, args.episodes, seed=args.seed, progress=bar)
    elapsed = time.perf_counter() - start
    env.close()
    meta = {
        "policy": args.policy,
        "backend": args.backend,
        "episodes": args.episodes,
        "seed": args.seed,
        "env": {
            "size": args.size,
            "density": args.density,
            "n_agents": args.agents,
            "max_steps": args.max_steps,
        },
        "wall_seconds": round(elapsed, 3),
    }
    print(
        f"{args.policy} on {args.backend}, {args.size}×{args.size}, density {args.density}, "
        f"{args.agents} agents, {args.episodes} episodes (seeds {args.seed}..{args.seed + args.episodes - 1}), "
        f"{elapsed:.1f} s"
    )
    for key, value in results.items():
        print(f"  {key:<15} {value}")
    if args.json:
        write_json(args.json, results, meta)
        print(f"wrote {args.json}")
    else:
        json.dumps(to_json(results, meta))  # the JSON form must always be serializable
    return 0
