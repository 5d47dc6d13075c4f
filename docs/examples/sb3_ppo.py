"""Train mjnav with an outside trainer: Stable-Baselines3 PPO over SuperSuit.

One policy, shared by both robots (parameter sharing, as SuperSuit's vector env
sees each agent as one sub-env), on the flat observation of ``mjnav.envs.flat``. Then
team success and SPL of the trained policy and of random moves on the same held-out
mazes, and the frontier planner's. Needs ``pip install -e ".[test]"`` (supersuit and stable-baselines3).

    python docs/examples/sb3_ppo.py --steps 1000000
"""

from __future__ import annotations

import argparse
import time
from typing import Any

import numpy as np
import supersuit as ss
from stable_baselines3 import PPO
from stable_baselines3.common.utils import set_random_seed

import mjnav
from learners.evaluation.baselines import make_baseline
from learners.evaluation.evaluate import evaluate

# The quickstart scenario's world: 9×9 mazes at density 0.15, 2 robots, 6-bit
# messages, 128-step episodes.
ENV = {"size": 9, "density": 0.15, "n_agents": 2, "comm_bits": 6, "max_steps": 128}


def make_vec_env(copies: int, seed: int):
    env = mjnav.parallel_env("grid", flat="onehot", **ENV)
    vec = ss.pettingzoo_env_to_vec_env_v1(env)
    vec = ss.concat_vec_envs_v1(vec, copies, num_cpus=0, base_class="stable_baselines3")
    # SuperSuit 3.11's SB3 wrapper has no seed(); its inner vector env takes the seed
    # (copy i gets seed + i).
    vec.venv.reset(seed=seed)
    return vec


class SB3Policy:
    """A trained SB3 model as an ``learners.evaluation.evaluate.EpisodePolicy`` of the ``Dict`` env."""

    def __init__(self, model: PPO, flat: mjnav.FlatNavEnv):
        self.model = model
        self.flat = flat

    def reset(self, layout: Any, infos: dict[str, dict[str, Any]]) -> None:
        pass

    def act(self, observations: dict, infos: dict) -> dict[str, Any]:
        names = list(observations)
        batch = np.stack([self.flat.flatten_observation(observations[a]) for a in names])
        moves = self.model.predict(batch, deterministic=False)[0]
        return {a: self.flat.unflatten_action(a, m) for a, m in zip(names, moves, strict=True)}


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=1_000_000, help="agent-steps of training")
    parser.add_argument("--copies", type=int, default=8, help="env copies (x2 robots each)")
    parser.add_argument("--episodes", type=int, default=1000, help="held-out evaluation episodes")
    parser.add_argument("--seed", type=int, default=0)
    args = parser.parse_args(argv)

    set_random_seed(args.seed)  # SB3 seeds torch's global generator
    vec = make_vec_env(args.copies, args.seed)
    model = PPO(
        "MlpPolicy",
        vec,
        n_steps=256,
        batch_size=1024,
        n_epochs=4,
        learning_rate=5e-4,
        gamma=0.99,
        gae_lambda=0.95,
        ent_coef=0.01,
        device="cpu",
        verbose=0,
    )
    start = time.perf_counter()
    model.learn(total_timesteps=args.steps)
    minutes = (time.perf_counter() - start) / 60
    vec.close()

    # The project's evaluation on the Dict env: the same held-out mazes for every policy.
    flat = mjnav.parallel_env("grid", flat="onehot", **ENV)
    env = flat.unwrapped
    policies = {"PPO": SB3Policy(model, flat)}
    for name in ("random", "frontier"):
        rng = np.random.default_rng(args.seed)
        policies[name] = make_baseline(name, env.possible_agents, ENV["comm_bits"], rng)
    print(f"SB3 PPO, {args.steps:,} agent-steps in {minutes:.1f} min on the grid backend")
    for name, policy in policies.items():
        m = evaluate(env, policy, args.episodes, seed=10_000)
        print(
            f"{name:>9}: team success {m['team_success']}, SPL {m['spl']}, "
            f"reward {m['reward']} ({args.episodes} episodes)"
        )


if __name__ == "__main__":
    main()
