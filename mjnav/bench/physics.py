"""Decision steps per second of the MuJoCo backend, beside the bare MuJoCo loop.

Both robots move every step (each picks a move into a free cell), both egocentric
cameras are rendered and segmented. The bare loop then replays the same number of
``mj_step`` calls (same ``nstep`` per call) and renders on the same scene with no env
code around them, so the ratio is the env's overhead. One core (the process pins
itself to CPU 0), EGL unless MUJOCO_GL says otherwise. Prints figures; asserts nothing.

    mjnav bench physics [--steps 1000] [--size 15]
"""

from __future__ import annotations

import argparse
import os
import time

import numpy as np

os.environ.setdefault("MUJOCO_GL", "egl")

import mjnav  # noqa: E402
from mjnav.world.maze import MOVES  # noqa: E402


def free_moves(env: mjnav.CoopNavEnv, rng: np.random.Generator) -> dict[str, int]:
    """A move into a free cell for every robot (the driver knows the map; the env does not)."""
    actions = {}
    walls = env.layout.walls
    for i, agent in enumerate(env.agents):
        r, c = env.positions[i]
        free = [m for m, (dr, dc) in enumerate(MOVES) if not walls[r + dr, c + dc]]
        actions[agent] = int(rng.choice(free))
    return actions


def run_env(steps: int, size: int, seed: int) -> dict[str, float]:
    """Time ``steps`` decision steps; episode resets (a model rebuild) are not timed."""
    env = mjnav.parallel_env("mujoco", size=size, density=0.15, max_steps=10**9)
    env.reset(seed=seed)
    rng = np.random.default_rng(seed)
    for _ in range(10):  # warm up: renderers, caches
        env.step(free_moves(env, rng))
    totals = {"elapsed": 0.0, "sim": 0.0, "physics_steps": 0, "renders": 0, "steps": 0}
    while totals["steps"] < steps:
        world, cameras = env.backend.world, env.backend.cameras
        physics0, renders0, sim0 = world.n_physics_steps, cameras.n_renders, world.time
        start = time.perf_counter()
        while env.agents and totals["steps"] < steps:
            env.step(free_moves(env, rng))
            totals["steps"] += 1
        totals["elapsed"] += time.perf_counter() - start
        totals["sim"] += world.time - sim0
        totals["physics_steps"] += world.n_physics_steps - physics0
        totals["renders"] += cameras.n_renders - renders0
        if not env.agents:
            env.reset()  # every robot reached the goal: a new maze
            env.step(free_moves(env, rng))  # first step builds the renderers: untimed
    totals["env"] = env
    return totals


def run_bare(env: mjnav.CoopNavEnv, physics_steps: int, renders: int) -> float:
    from mjnav.physics.mj import mujoco

    backend = env.backend
    world, cameras = backend.world, backend.cameras
    model, data = world.model, world.data
    nstep = backend.config.control_every
    renderer = cameras._renderer(cameras.ego_size, cameras.ego_size)
    calls = physics_steps // nstep
    per_call = renders / max(calls, 1)
    start = time.perf_counter()
    owed = 0.0
    cams = world.ego_cameras
    k = 0
    for _ in range(calls):
        mujoco.mj_step(model, data, nstep)
        owed += per_call
        while owed >= 1.0:
            renderer.update_scene(data, camera=cams[k % len(cams)])
            renderer.render()
            k += 1
            owed -= 1.0
    return time.perf_counter() - start


def run_memory_maze(seconds: float, seed: int) -> float | None:
    """Steps/s of Memory Maze 9×9 (one 64×64 egocentric camera), random actions, if installed.

    memory-maze imports the old ``gym``; registering gymnasium under that name lets it
    load (install it with ``pip install --no-deps memory-maze``).
    """
    import sys
    import warnings

    sys.modules.setdefault("gym", __import__("gymnasium"))
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            from memory_maze import tasks
    except ImportError:
        return None
    env = tasks.memory_maze_9x9(seed=seed)
    rng = np.random.default_rng(seed)
    n_actions = env.action_spec().num_values
    env.reset()
    steps, start = 0, time.perf_counter()
    while time.perf_counter() - start < seconds:
        if env.step(int(rng.integers(n_actions))).last():
            env.reset()
        steps += 1
    return steps / (time.perf_counter() - start)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(
        prog="mjnav bench physics", description=__doc__.splitlines()[0]
    )
    parser.add_argument("--steps", type=int, default=1000)
    parser.add_argument("--size", type=int, default=15)
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)
    if hasattr(os, "sched_setaffinity"):
        os.sched_setaffinity(0, {min(os.sched_getaffinity(0))})
    t = run_env(args.steps, args.size, args.seed)
    env = t["env"]
    steps, elapsed = t["steps"], t["elapsed"]
    bare = run_bare(env, t["physics_steps"], t["renders"])
    timestep = env.backend.world.model.opt.timestep
    env.close()
    print(f"MUJOCO_GL={os.environ['MUJOCO_GL']}, {args.size}×{args.size}, 2 robots, one core")
    print(f"  decision steps        {steps}")
    print(f"  decision steps/s      {steps / elapsed:8.1f}")
    print(f"  mj_step per decision  {t['physics_steps'] / steps:8.1f} (timestep {timestep} s)")
    print(f"  renders per decision  {t['renders'] / steps:8.1f}")
    print(f"  sim s per wall s      {t['sim'] / elapsed:8.1f}")
    print(f"  bare loop steps/s     {steps / bare:8.1f} (same mj_step calls and renders)")
    print(f"  env overhead          {elapsed / bare:8.2f}× the bare loop")
    maze = run_memory_maze(10.0, args.seed)
    if maze is None:
        print("  Memory Maze 9×9       not installed (pip install --no-deps memory-maze)")
    else:
        print(f"  Memory Maze 9×9       {maze:8.1f} steps/s (random actions, same process)")


if __name__ == "__main__":
    main()
