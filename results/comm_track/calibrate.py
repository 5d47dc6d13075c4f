"""The horizon of a communication-track scenario, calibrated with the planner references.

Plays baselines (``learners.evaluation.baselines``) on a scenario's held-out episodes
exactly as ``mjnav run`` plays them (its first variant's env, the evaluation's episode
seeds, the baseline's generator seeded 0), once per ``max_steps_factor``, and prints one
Markdown row per factor and baseline: team success and SPL, each with its 95% interval.
Trains nothing. Usage::

    python results/comm_track/calibrate.py SCENARIO [--eval maze] [--factors 2 3 4 6]
        [--baselines frontier oracle_message] [--episodes N]
"""

from __future__ import annotations

import argparse
import dataclasses
import time

import numpy as np

import mjnav
from learners.evaluation.baselines import make_baseline
from learners.evaluation.evaluate import evaluate
from mjnav.experiments.scenario import load_scenario


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("scenario")
    parser.add_argument("--eval", default="maze", help="the [[eval]] whose episodes are played")
    parser.add_argument("--factors", type=float, nargs="+", default=[2.0, 3.0, 4.0, 6.0])
    parser.add_argument("--baselines", nargs="+", default=["frontier", "oracle_message"])
    parser.add_argument("--episodes", type=int, default=0, help="0: the evaluation's own")
    args = parser.parse_args()
    scenario = load_scenario(args.scenario)
    spec = next(e for e in scenario.evals if e.name == args.eval)
    base = scenario.eval_env(scenario.variants[0], spec)
    episodes = args.episodes or spec.episodes
    print(
        f"| factor | baseline | team success | SPL | episodes {episodes}, seeds {spec.seed}.. |",
        flush=True,
    )
    print("|---|---|---|---|---|")
    for factor in args.factors:
        env = mjnav.parallel_env(
            spec.backend, config=dataclasses.replace(base, max_steps_factor=factor)
        )
        for name in args.baselines:
            start = time.perf_counter()
            agent = make_baseline(
                name, env.possible_agents, env.config.comm_bits, np.random.default_rng(0)
            )
            result = evaluate(env, agent, episodes, seed=spec.seed)
            wall = time.perf_counter() - start
            print(
                f"| {factor:g} | {name} | {result['team_success']} | {result['spl']} | {wall:.0f} s |",
                flush=True,
            )
        env.close()


if __name__ == "__main__":
    main()
