"""``mjnav doctor``: which OpenGL backends render here, and how fast.

MuJoCo fixes its GL backend when it is first imported, so each backend is tried in a
child process of its own (``mjnav.physics.gl.probe``).
"""

from __future__ import annotations

import argparse
import os

NAME = "doctor"
HELP = "Check which GL backends (egl, osmesa, glfw) render MuJoCo frames here, and how fast."


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--frames", type=int, default=200, help="frames per backend (default: 200)")
    parser.add_argument("--size", type=int, default=64, help="frame side in pixels (default: 64)")
    parser.add_argument(
        "--backends",
        default="egl,osmesa,glfw",
        help="comma-separated MUJOCO_GL values to try (default: egl,osmesa,glfw)",
    )


def run(args: argparse.Namespace) -> int:
    from mjnav.physics import gl

    backends = [b.strip() for b in args.backends.split(",") if b.strip()]
    print(f"MUJOCO_GL is {os.environ.get('MUJOCO_GL') or 'unset'}")
    working = []
    for backend in backends:
        result = gl.probe(backend, frames=args.frames, size=args.size)
        if result.ok:
            working.append(backend)
            print(
                f"  {backend:<8} ok    {result.ms_per_frame:7.3f} ms per {args.size}×{args.size} frame"
            )
        else:
            print(f"  {backend:<8} fails ({result.error})")
    headless = [b for b in gl.CANDIDATES if b in working]
    if os.environ.get("MUJOCO_GL"):
        print(f"mjnav renders with MUJOCO_GL={os.environ['MUJOCO_GL']} (set by you)")
    elif headless:
        print(f"mjnav would pick MUJOCO_GL={headless[0]}")
    else:
        print(gl.INSTALL_HINT)
        return 1
    return 0
