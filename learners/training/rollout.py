"""What a worker's update is made from: a rollout of the team on its env copies, the state
carried between rollouts, and the advantages of every agent's two critics.

Shared by the A3C loss (``learners.training.worker.rollout_loss``) and PPO's
(``learners.training.ppo``).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
import torch
from torch import Tensor, nn

from learners.evaluation.metrics import batch_episode_metrics
from learners.networks.policy import PolicyOutput
from learners.networks.team import TeamCarry, choose_moves, sent_bits, team_step
from learners.training.config import A3CConfig, TrainSpec
from learners.training.returns import (
    RunningScale,
    gae,
    listening_bonus,
    normalize,
    signalling_bonus,
)
from mjnav.envs.batch import BatchGridWorld, BatchObs, BatchStep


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
    return torch.stack(
        [
            torch.stack(
                [o.move_value, o.move_value if o.message_value is None else o.message_value], -1
            )
            for o in outputs
        ],
        1,
    )


@torch.no_grad()
def truncation_values(
    policies: nn.ModuleList,
    result: BatchStep,
    outputs: list[PolicyOutput],
    size: tuple[int, int],
    moves: np.ndarray,
) -> Tensor:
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
    last = team_step(
        policies,
        final,
        hidden,
        sent,
        size,
        arrived=result.reached_goal[copies],
        last_moves=moves[copies],
    )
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
        flat(rewards[..., None].expand(t, b, n, k)),
        flat(values),
        flat(next_values),
        flat(expand(terminated)),
        flat(expand((terminated + truncated).clamp_max(1.0))),
        cfg.gamma,
        cfg.gae_lambda,
    )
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


def time_major(steps: list[PolicyOutput]) -> PolicyOutput:
    """One agent's per-step outputs as one output, every tensor field stacked over the
    steps: (T, B, ...), the abstraction loss (T,)."""
    fields = {}
    for f in dataclasses.fields(PolicyOutput):
        values = [getattr(o, f.name) for o in steps]
        fields[f.name] = None if values[0] is None else torch.stack(values)
    return PolicyOutput(**fields)


def values_of_steps(out: PolicyOutput) -> Tensor:
    """(..., 2) one agent's move and message values (the move value twice without one)."""
    message = out.move_value if out.message_value is None else out.message_value
    return torch.stack([out.move_value, message], -1)


def channel_bonuses(
    cfg: A3CConfig, steps: PolicyOutput, active: Tensor, info: dict[str, float], prefix: str
) -> Tensor:
    """The weighted signalling and listening bonuses of one agent's steps (0 when both
    weights are 0), each logged in ``info`` under ``prefix``; shared with PPO's loss.
    A policy with a message head but nobody to hear it (one agent) has no listening
    policies (``AgentPolicy.listening_moves``): its listening bonus is 0. ``steps`` is
    the agent's outputs over the rollout, time-major (``time_major``)."""
    total = torch.zeros(())
    if cfg.signalling_coef > 0:
        signalling = signalling_bonus(steps.message_logits)
        total = total + cfg.signalling_coef * signalling
        info[f"{prefix}signalling"] = signalling.item()
    if cfg.listening_coef > 0 and steps.listening_move_logits is not None:
        listening = listening_bonus(
            steps.listening_move_logits, steps.counterfactual_move_logits, active
        )
        total = total + cfg.listening_coef * listening
        info[f"{prefix}listening"] = listening.item()
    return total
