"""``mjnav video``: write an MP4 of one seeded episode (random moves) on either backend."""

from __future__ import annotations

import argparse

import mjnav
from mjnav.errors import UserError

NAME = "video"
HELP = "Write an H.264 MP4 of one episode: overview, each robot's camera and tiles, message bits."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--backend", default="mujoco", help="env backend (default: mujoco)")
    parser.add_argument("--out", default="rollout.mp4", help="output file (default: rollout.mp4)")
    parser.add_argument("--steps", type=int, default=40, help="decision steps (default: 40)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default: 0)")
    parser.add_argument("--size", type=int, default=11, help="maze side in cells (default: 11)")
    parser.add_argument(
        "--density", type=float, default=0.15, help="clutter density (default: 0.15)"
    )
    parser.add_argument("--agents", type=int, default=2, help="number of robots (default: 2)")
    parser.add_argument("--comm-bits", type=int, default=6, help="message bits (default: 6)")
    parser.add_argument("--fps", type=int, default=15, help="frames per second (default: 15)")


def run(args: argparse.Namespace) -> int:
    from mjnav.video import record_rollout

    if args.steps < 1:
        raise UserError(f"--steps must be at least 1, got {args.steps}")
    env = mjnav.parallel_env(
        args.backend,
        size=args.size,
        density=args.density,
        n_agents=args.agents,
        comm_bits=args.comm_bits,
        max_steps=args.steps,
    )
    try:
        frames = record_rollout(env, args.out, args.steps, seed=args.seed, fps=args.fps)
    finally:
        env.close()
    print(f"wrote {args.out}: {frames} frames at {args.fps} fps ({args.backend} backend)")
    return 0
