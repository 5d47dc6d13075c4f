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
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from learners.evaluation.metrics import batch_episode_metrics
from learners.networks.normalization import load_statistics, statistics
from learners.networks.policy import PolicyOutput, make_policies, set_listening
from learners.networks.team import TeamCarry, choose_moves, sent_bits, team_step
from learners.training.child_signals import ignore_interrupts
from learners.training.config import (
    A3CConfig,
    TrainSpec,
    abstraction_weight,
    entropy_weight,
    learning_rate,
)
from learners.training.returns import (
    RunningScale,
    actor_critic_loss,
    gae,
    listening_bonus,
    normalize,
    signalling_bonus,
)
from learners.training.shared_adam import SharedAdam
from mjnav.envs.batch import BatchGridWorld, BatchObs, BatchStep
from mjnav.envs.vector import make_batch_env


@dataclass
class Rollout:
    """One rollout, kept for the update: outputs per step and agent, the env's replies."""

    outputs: list[list[PolicyOutput]] = field(default_factory=list)
    moves: list[Tensor] = field(default_factory=list)
    rewards: list[np.ndarray] = field(default_factory=list)
    terminated: list[np.ndarray] = field(default_factory=list)
    truncated: list[np.ndarray] = field(default_factory=list)
    active: list[np.ndarray] = field(default_factory=list)
    """bool (B, N) per step: the agent had not arrived yet, so its move mattered."""
    final_values: list[Tensor] = field(default_factory=list)
    """(B, N, 2) per step: move and message values of the final observation of copies
    truncated at that step (zeros elsewhere)."""
    episodes: list[dict[str, float]] = field(default_factory=list)
    observations: list[BatchObs] = field(default_factory=list)
    """What the team saw at each step (PPO replays the rollout from them)."""
    start_hidden: list[Tensor | None] = field(default_factory=list)
    """Each agent's recurrent state when the rollout began."""
    start_sent: list[Tensor] | None = None
    """Each agent's bits sent on the step before the rollout (None on the first)."""
    last_moves: list[np.ndarray] = field(default_factory=list)
    """int (B, N) per step: every agent's previous move (-1 at an episode's start)."""


@dataclass
class WorkerState:
    """What carries over from one rollout to the next."""

    obs: BatchObs
    team: TeamCarry
    """The team's recurrent state, sent bits, arrivals and last moves."""
    returns: np.ndarray
    """float (B, N) every agent's reward so far in the current episodes."""
    collisions: np.ndarray
    """float (B,) collisions so far in the current episodes."""
    scale: RunningScale = field(default_factory=RunningScale)
    """Running RMS of the advantages (``advantage_norm = "running"``)."""
    global_step: int = 0
    """Decision steps of the whole run so far (set by the worker; drives the
    abstraction warm-up)."""
    progress: float = 0.0
    """Fraction of the run's budget spent (``learners.training.config.training_progress``,
    set by the worker; drives the learning-rate and entropy schedules)."""

    def detach(self) -> None:
        """Cut the graph at the rollout boundary (truncated backpropagation)."""
        self.team.detach()


def values_of(outputs: list[PolicyOutput]) -> Tensor:
    """(B, N, 2): every agent's move and message values (the move value twice without one)."""
    return torch.stack([torch.stack([o.move_value, o.move_value if o.message_value is None
                                     else o.message_value], -1) for o in outputs], 1)  # fmt: skip


@torch.no_grad()
def truncation_values(
    policies: nn.ModuleList, result: BatchStep, outputs: list[PolicyOutput],
    size: tuple[int, int], moves: np.ndarray,
) -> Tensor:  # fmt: skip
    """(B, N, 2) values of the final observations of the copies truncated by this step
    (``moves``, int (B, N), the moves that led to them)."""
    batch = result.rewards.shape[0]
    values = torch.zeros(batch, len(policies), 2)
    if result.final_obs is None or not result.truncated.any():
        return values
    order = np.flatnonzero(result.truncated[result.done])  # rows of final_obs
    copies = result.done[order]
    final = result.final_obs.take(order)
    index = torch.from_numpy(copies)
    hidden = [None if o.hidden is None else o.hidden[index] for o in outputs]
    sent = None if outputs[0].message_bits is None else [o.message_bits[index] for o in outputs]
    last = team_step(policies, final, hidden, sent, size, arrived=result.reached_goal[copies],
                     last_moves=moves[copies])  # fmt: skip
    values[index] = values_of(last)
    return values


def collect(
    policies: nn.ModuleList, env: BatchGridWorld, state: WorkerState, t_max: int
) -> Rollout:
    """Run ``t_max`` steps with gradients kept; finished copies reset themselves."""
    team = state.team
    rollout = Rollout(start_hidden=list(team.hidden), start_sent=team.sent)
    for _ in range(t_max):
        rollout.observations.append(state.obs)
        rollout.last_moves.append(team.last_moves)
        rollout.active.append(~team.arrived)
        outputs = team.act(policies, state.obs, env.config.size)
        moves = choose_moves(outputs)  # (B, N), sampled with torch's generator
        result = env.step(moves.numpy(), sent_bits(outputs))
        done = result.terminated | result.truncated
        state.returns += result.rewards
        state.collisions += result.collisions.sum(axis=1)
        rollout.episodes += [
            batch_episode_metrics(result, int(b), state.returns[b], float(state.collisions[b]))
            for b in result.done
        ]
        state.returns[done] = 0.0
        state.collisions[done] = 0.0
        taken = moves.numpy()
        rollout.final_values.append(
            truncation_values(policies, result, outputs, env.config.size, taken)
        )
        team.advance(outputs, taken, done, result.reached_goal)  # new episodes start from zeros
        state.obs = result.obs
        rollout.outputs.append(outputs)
        rollout.moves.append(moves)
        rollout.rewards.append(result.rewards)
        rollout.terminated.append(result.terminated)
        rollout.truncated.append(result.truncated)
    return rollout


def stack(steps: list[PolicyOutput], name: str) -> Tensor:
    """One ``PolicyOutput`` field over the rollout, time-major: (T, ...)."""
    return torch.stack([getattr(o, name) for o in steps])


def rollout_advantages(
    rollout: Rollout, values: Tensor, bootstrap: Tensor, spec: TrainSpec
) -> Tensor:
    """GAE (T, B, N, 2) of every agent's two critics; values (T, B, N, 2), bootstrap (B, N, 2)."""
    cfg = spec.a3c
    rewards = torch.from_numpy(np.stack(rollout.rewards)).float()  # (T, B, N)
    if cfg.team_reward:
        rewards = rewards.sum(-1, keepdim=True).expand_as(rewards)
    terminated = torch.from_numpy(np.stack(rollout.terminated)).float()  # (T, B)
    truncated = torch.from_numpy(np.stack(rollout.truncated)).float()
    values = values.detach()
    following = torch.cat([values[1:], bootstrap[None]])  # V(s_{t+1}) in the same copy
    finals = torch.stack(rollout.final_values)
    next_values = torch.where(truncated[..., None, None] > 0, finals, following)
    t, b, n, k = values.shape
    flat = lambda x: x.movedim(0, -1).reshape(-1, t).T  # (T, B·N·2)  # noqa: E731
    expand = lambda x: x[:, :, None, None].expand(t, b, n, k)  # noqa: E731
    out = gae(
        flat(rewards[..., None].expand(t, b, n, k)), flat(values), flat(next_values),
        flat(expand(terminated)), flat(expand((terminated + truncated).clamp_max(1.0))),
        cfg.gamma, cfg.gae_lambda,
    )  # fmt: skip
    return out.T.reshape(b, n, k, t).movedim(-1, 0)


def scale_advantages(adv: Tensor, active: Tensor, state: WorkerState, how: str) -> Tensor:
    """(T, B, N, 2) actor weights from the advantages by ``A3CConfig.advantage_norm``."""
    if how == "running":
        return state.scale(adv)
    if how == "none":
        return adv
    out = torch.empty_like(adv)
    for i in range(adv.shape[2]):
        out[..., i, 0] = normalize(adv[..., i, 0], active[..., i])
        out[..., i, 1] = normalize(adv[..., i, 1])
    return out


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
            stack(steps, "move_logits"), actions, values[..., i, 0], returns[..., i, 0],
            weights, active[..., i],
        )  # fmt: skip
        abstraction = stack(steps, "abstraction_loss").mean()
        loss = move.total(cfg.value_coef, entropy) + abstraction_coef * abstraction
        info |= {f"agent{i}_policy": move.policy.item(), f"agent{i}_value": move.value.item(),
                 f"agent{i}_entropy": move.entropy.item(),
                 f"agent{i}_abstraction": abstraction.item()}  # fmt: skip
        if steps[0].message_value is not None:
            weights = scaled[..., i, 1]
            message = actor_critic_loss(
                stack(steps, "message_logits"), stack(steps, "message_symbol"),
                values[..., i, 1], returns[..., i, 1], weights,
            )  # fmt: skip
            loss = loss + message.total(cfg.value_coef, cfg.message_entropy_coef)
            info[f"agent{i}_message_entropy"] = message.entropy.item()
            loss = loss - channel_bonuses(cfg, steps, active[..., i], info, f"agent{i}_")
        total = total + loss
    info["total"] = total.item()
    info["entropy_coef"] = entropy  # the schedules' values, for TensorBoard
    info["lr"] = learning_rate(cfg, state.progress)
    return total, info


def channel_bonuses(
    cfg: A3CConfig, steps: list[PolicyOutput], active: Tensor, info: dict[str, float], prefix: str
) -> Tensor:
    """The weighted signalling and listening bonuses of one agent's steps (0 when both
    weights are 0), each logged in ``info`` under ``prefix``; shared with PPO's loss.
    A policy with a message head but nobody to hear it (one agent) has no listening
    policies (``AgentPolicy.listening_moves``): its listening bonus is 0."""
    total = torch.zeros(())
    if cfg.signalling_coef > 0:
        signalling = signalling_bonus(stack(steps, "message_logits"))
        total = total + cfg.signalling_coef * signalling
        info[f"{prefix}signalling"] = signalling.item()
    if cfg.listening_coef > 0 and steps[0].listening_move_logits is not None:
        listening = listening_bonus(stack(steps, "listening_move_logits"),
                                    stack(steps, "counterfactual_move_logits"), active)  # fmt: skip
        total = total + cfg.listening_coef * listening
        info[f"{prefix}listening"] = listening.item()
    return total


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
    # Seeding block of this worker: torch's global RNG drives move, message and
    # abstractor sampling; the env copies are seeded from the same seed.
    torch.manual_seed(seed)
    # Built here, in the worker: MuJoCo envs create their renderers in this process.
    env = make_batch_env(spec.env, spec.a3c.envs_per_worker, spec.backend, spec.physics)
    local = make_policies(spec.policy)
    set_listening(local, spec.a3c.listening_coef > 0)  # the listening bonus's counterfactual
    n = env.num_envs
    state = WorkerState(
        env.reset(seed % 2**31), TeamCarry.start(local, n), np.zeros((n, spec.env.n_agents)),
        np.zeros(n),
    )  # fmt: skip
    return env, local, state


def train_on_rollout(
    local: nn.ModuleList, env: BatchGridWorld, state: WorkerState, spec: TrainSpec,
    step: Callable[[], float],
) -> tuple[Rollout, dict[str, float], int]:  # fmt: skip
    """One rollout and its update(s) by ``spec.a3c.algorithm``; returns the update count.

    ``step()`` applies ``local``'s gradients and returns their norm (A3C: once, PPO:
    after every minibatch).
    """
    if spec.a3c.algorithm == "ppo":
        from learners.training.ppo import ppo_rollout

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
    rank: int, seed: int, spec: TrainSpec, shared: nn.ModuleList, optimizer: SharedAdam,
    steps: Any, stop: Any, conn: Any, progress: Any,
) -> None:  # fmt: skip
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
    rank: int, seed: int, spec: TrainSpec, shared: nn.ModuleList, optimizer: SharedAdam,
    steps: Any, stop: Any, conn: Any, progress: Any,
) -> None:  # fmt: skip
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
        payload = {"steps": taken, "updates": updates, "episodes": rollout.episodes,
                   "losses": losses}  # fmt: skip
        try:
            conn.send(("update", rank, payload))
        except (BrokenPipeError, ConnectionResetError) as exc:
            raise ParentGone from exc
    if hasattr(env, "close"):  # MuJoCo envs close their renderers in this process
        env.close()
