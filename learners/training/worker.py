"""One A3C worker process: t_max-step rollouts on its env copies, asynchronous updates.

Each worker copies the shared models, runs ``t_max`` decision steps on its own
``mjnav.envs.batch.BatchGridWorld`` (``envs_per_worker`` copies), computes the loss of every
agent's two actor-critics plus the weighted abstraction loss, and writes its gradients
into the shared parameters for the shared Adam to apply, without a lock (Hogwild, as
in Mnih et al. 2016).

All agents are updated from one backward pass: their losses are coupled through the
messages (``learners.networks.team.team_step`` relays each sender's straight-through bits to
the receivers, so a receiver's loss reaches the sender's message head).

The loss (``rollout_loss``): GAE(λ) advantages, normalised over the rollout, of the
team return (the sum of every agent's reward, the paper's objective; ``team_reward``
off gives each agent its own). Termination (everyone arrived) cuts the bootstrap;
truncation at ``max_steps`` does not: the target bootstraps from the value of the
final observation, which ``collect`` evaluates for the truncated copies (random play
truncates 39% of the paper setting's episodes, so treating it as terminal taught the
critic that time runs out). An agent that has arrived waits on the goal and its moves
are ignored, so its move policy terms are masked out; its critics and its message
policy keep learning.

Reports go to the parent through this worker's own pipe (one writer per pipe, so a
worker killed mid-write can block no other): ``("update", rank, payload)`` after every
update (steps taken, finished episodes, losses), ``("error", rank, traceback)`` when
the worker fails, just before it exits with code 1. A worker ignores SIGINT from its
start (``learners.training.child_signals``; the parent stops it through ``stop``) and
exits quietly with code 1 when its pipe is broken (the parent is gone).
"""

from __future__ import annotations

import contextlib
import multiprocessing as mp
import traceback
from collections.abc import Callable
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from learners.networks.normalization import load_statistics, statistics
from learners.networks.policy import make_policies, set_listening
from learners.networks.team import TeamCarry
from learners.training.allocator import retain_freed_memory
from learners.training.child_signals import ignore_interrupts
from learners.training.config import (
    TrainSpec,
    abstraction_weight,
    entropy_weight,
    learning_rate,
)
from learners.training.ppo import ppo_rollout
from learners.training.returns import (
    actor_critic_loss,
)
from learners.training.rollout import (
    Rollout,
    WorkerState,
    channel_bonuses,
    collect,
    rollout_advantages,
    scale_advantages,
    stack,
    time_major,
    values_of,
)
from learners.training.shared_adam import SharedAdam
from mjnav.envs.batch import BatchGridWorld
from mjnav.envs.vector import make_batch_env


def rollout_loss(
    policies: nn.ModuleList, rollout: Rollout, state: WorkerState, spec: TrainSpec
) -> tuple[Tensor, dict[str, float]]:
    """Σ over agents of both actor-critic losses and the weighted abstraction loss."""
    cfg = spec.a3c
    with torch.no_grad():
        last = state.team.act(policies, state.obs, spec.env.size)
    values = torch.stack([values_of(outputs) for outputs in rollout.outputs])  # (T, B, N, 2)
    adv = rollout_advantages(rollout, values, values_of(last), spec)
    returns = adv + values.detach()
    active = torch.from_numpy(np.stack(rollout.active))  # (T, B, N)
    scaled = scale_advantages(adv, active, state, cfg.advantage_norm)
    abstraction_coef = abstraction_weight(cfg, state.global_step)
    entropy = entropy_weight(cfg, state.progress)
    total = torch.zeros(())
    info: dict[str, float] = {}
    for i in range(len(policies)):
        steps = [outputs[i] for outputs in rollout.outputs]
        weights = scaled[..., i, 0]
        actions = torch.stack([m[:, i] for m in rollout.moves])
        move = actor_critic_loss(
            stack(steps, "move_logits"),
            actions,
            values[..., i, 0],
            returns[..., i, 0],
            weights,
            active[..., i],
        )
        abstraction = stack(steps, "abstraction_loss").mean()
        loss = move.total(cfg.value_coef, entropy) + abstraction_coef * abstraction
        info |= {
            f"agent{i}_policy": move.policy.item(),
            f"agent{i}_value": move.value.item(),
            f"agent{i}_entropy": move.entropy.item(),
            f"agent{i}_abstraction": abstraction.item(),
        }
        if steps[0].message_value is not None:
            weights = scaled[..., i, 1]
            message = actor_critic_loss(
                stack(steps, "message_logits"),
                stack(steps, "message_symbol"),
                values[..., i, 1],
                returns[..., i, 1],
                weights,
            )
            loss = loss + message.total(cfg.value_coef, cfg.message_entropy_coef)
            info[f"agent{i}_message_entropy"] = message.entropy.item()
            loss = loss - channel_bonuses(
                cfg, time_major(steps), active[..., i], info, f"agent{i}_"
            )
        total = total + loss
    info["total"] = total.item()
    info["entropy_coef"] = entropy  # the schedules' values, for TensorBoard
    info["lr"] = learning_rate(cfg, state.progress)
    return total, info


def apply_gradients(local: nn.ModuleList, optimizer: SharedAdam, max_grad_norm: float) -> float:
    """Clip the local gradients, hand them to the shared parameters, step; returns the norm."""
    params = list(local.parameters())
    norm = float(nn.utils.clip_grad_norm_(params, max_grad_norm))
    for shared, own in zip(optimizer.parameters(), params, strict=True):
        shared.grad = None if own.grad is None else own.grad.clone()
    optimizer.step()
    return norm


def start_worker(spec: TrainSpec, seed: int) -> tuple[BatchGridWorld, nn.ModuleList, WorkerState]:
    """A worker's env copies, local models and carried state, all seeded from ``seed``.

    Shared by the process workers here and the Ray actors (``learners.training.ray_a3c``).
    """
    # Freed blocks stay in the worker: every step reallocates the same large tensors.
    retain_freed_memory()
    # Seeding block of this worker: torch's global RNG drives move, message and
    # abstractor sampling; the env copies are seeded from the same seed.
    torch.manual_seed(seed)
    # Built here, in the worker: MuJoCo envs create their renderers in this process.
    env = make_batch_env(spec.env, spec.a3c.envs_per_worker, spec.backend, spec.physics)
    local = make_policies(spec.policy)
    set_listening(local, spec.a3c.listening_coef > 0)  # the listening bonus's counterfactual
    n = env.num_envs
    state = WorkerState(
        env.reset(seed % 2**31),
        TeamCarry.start(local, n),
        np.zeros((n, spec.env.n_agents)),
        np.zeros(n),
    )
    return env, local, state


def train_on_rollout(
    local: nn.ModuleList,
    env: BatchGridWorld,
    state: WorkerState,
    spec: TrainSpec,
    step: Callable[[], float],
) -> tuple[Rollout, dict[str, float], int]:
    """One rollout and its update(s) by ``spec.a3c.algorithm``; returns the update count.

    ``step()`` applies ``local``'s gradients and returns their norm (A3C: once, PPO:
    after every minibatch).
    """
    if spec.a3c.algorithm == "ppo":
        rollout, losses = ppo_rollout(local, env, state, spec, step)
        return rollout, losses, spec.a3c.epochs * spec.a3c.minibatches
    rollout, losses = rollout_gradients(local, env, state, spec)
    losses["grad_norm"] = step()
    return rollout, losses, 1


def rollout_gradients(
    local: nn.ModuleList, env: BatchGridWorld, state: WorkerState, spec: TrainSpec
) -> tuple[Rollout, dict[str, float]]:
    """One ``t_max``-step rollout and its backward pass: ``local``'s grads hold the loss's."""
    state.detach()
    rollout = collect(local, env, state, spec.a3c.t_max)
    loss, losses = rollout_loss(local, rollout, state, spec)
    local.zero_grad(set_to_none=True)
    loss.backward()
    return rollout, losses


class ParentGone(Exception):
    """The pipe to the parent is broken: the trainer was killed."""


def worker_main(
    rank: int,
    seed: int,
    spec: TrainSpec,
    shared: nn.ModuleList,
    optimizer: SharedAdam,
    steps: Any,
    stop: Any,
    conn: Any,
    progress: Any,
) -> None:
    """Process entry point: train until ``stop`` is set or the step budget is spent.

    ``steps`` (the decision steps the parent has counted), ``progress`` (the fraction of
    the budget spent) and ``stop`` are lock-free shared values that only the parent
    writes; ``conn`` is this worker's end of a pipe.
    """
    # Ctrl-C reaches the whole process group: the parent alone decides, by setting
    # ``stop``, so that it can checkpoint after its workers have ended their update.
    # The parent started this process with SIGINT blocked (``child_signals``).
    ignore_interrupts()
    try:
        run_worker(rank, seed, spec, shared, optimizer, steps, stop, conn, progress)
    except ParentGone:
        raise SystemExit(1) from None  # no one to report to, or to train for
    except Exception:
        with contextlib.suppress(OSError):
            conn.send(("error", rank, traceback.format_exc()))
        raise SystemExit(1) from None


def run_worker(
    rank: int,
    seed: int,
    spec: TrainSpec,
    shared: nn.ModuleList,
    optimizer: SharedAdam,
    steps: Any,
    stop: Any,
    conn: Any,
    progress: Any,
) -> None:
    torch.set_num_threads(1)
    env, local, state = start_worker(spec, seed)
    parent = mp.parent_process()

    def step() -> float:  # apply local's gradients, then act with the shared weights
        norm = apply_gradients(local, optimizer, spec.a3c.max_grad_norm)
        load_statistics(shared, statistics(local))  # the running input norms, if any
        local.load_state_dict(shared.state_dict())
        return norm

    local.load_state_dict(shared.state_dict())
    while not stop.value and steps.value < spec.a3c.total_steps:
        if parent is not None and not parent.is_alive():
            break  # the trainer was killed: do not train on as an orphan
        state.global_step = int(steps.value)
        state.progress = float(progress.value)
        for group in optimizer.param_groups:  # this process's view of the shared Adam
            group["lr"] = learning_rate(spec.a3c, state.progress)
        rollout, losses, updates = train_on_rollout(local, env, state, spec, step)
        taken = spec.a3c.t_max * env.num_envs
        payload = {
            "steps": taken,
            "updates": updates,
            "episodes": rollout.episodes,
            "losses": losses,
        }
        try:
            conn.send(("update", rank, payload))
        except (BrokenPipeError, ConnectionResetError) as exc:
            raise ParentGone from exc
    if hasattr(env, "close"):  # MuJoCo envs close their renderers in this process
        env.close()
