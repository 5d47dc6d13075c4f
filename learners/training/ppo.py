"""PPO updates (Schulman et al. 2017) of the same per-agent policies, inside the A3C workers.

With ``algorithm = "ppo"`` a worker collects its ``t_max``-step rollout without a graph,
computes GAE once, then makes ``epochs`` passes over it in ``minibatches`` groups of env
copies, optimising the clipped surrogate. Every minibatch's gradient goes to the shared
Adam like an A3C update, so the process layout, the supervisor, checkpoints and
evaluation are the trainer's; only the update rule differs (the Ray trainer runs A3C
only).

Each minibatch is one batched replay (``replay``), not a step-by-step one: the
perception of all its T·copies views runs as one forward pass, and a feed-forward team
decides for all its steps at once as well (a recurrent one steps through time on the
batched perception, its state from the rollout's start, reset where episodes ended).
The outputs are those of the team acting step by step (tested against that
reference, values and gradients).

Why it is here: A3C's one gradient step per sample needed ~250k decision steps before
a flat MLP policy left random level on 9×9 mazes; reusing each rollout for several
clipped steps is the usual cure (a plain PPO outside this trainer solved the paper
setting in 15 minutes on one core; results/learning_probes.md).

Messages in the replay: the receivers read exactly the bits the channel delivered
(``relay`` keeps the forward values) with the gradient flowing to the senders' new
straight-through bits, so the message networks are trained across agents as in A3C;
each message policy's surrogate uses the log-probability of the symbol it sent.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable

import numpy as np
import torch
from torch import Tensor, nn

from learners.networks.normalization import frozen_statistics
from learners.networks.observations import ObservationBatch
from learners.networks.policy import PolicyOutput, relay
from learners.networks.team import (
    Perceived,
    TeamCarry,
    shared_perception,
    team_decide,
    team_inputs,
)
from learners.training.config import TrainSpec, abstraction_weight, entropy_weight
from learners.training.returns import masked_mean
from learners.training.rollout import (
    Rollout,
    WorkerState,
    channel_bonuses,
    collect,
    rollout_advantages,
    scale_advantages,
    time_major,
    values_of,
    values_of_steps,
)
from mjnav.envs.batch import BatchGridWorld, BatchObs


def replay(
    policies: nn.ModuleList, rollout: Rollout, copies: np.ndarray, size: tuple[int, int]
) -> list[PolicyOutput]:
    """Every agent's outputs (with gradients) over ``rollout`` for ``copies``, time-major:
    each field (T, len(copies), ...), the abstraction loss a scalar.

    The perception of every step runs as one batch (T·copies views an agent; it reads
    no recurrent state and no message). A recurrent team then decides step by step
    through the recorded observations, as it acted. A feed-forward team decides for
    every step at once: what each receiver read is known from the recording, so one
    pass gives every sender's straight-through bits and a second pass relays those of
    step t − 1 to the receivers at step t (``relay``). Both give the values of
    ``team.act`` at every step; the feed-forward path cuts the gradient through the
    channel after one hop (a receiver's loss reaches the sender's message head at the
    step before, not, through the bits that sender had received, the steps before it).
    """
    steps_obs = [obs.take(copies) for obs in rollout.observations]
    horizon = len(steps_obs)
    whole = BatchObs(
        np.concatenate([o.tiles for o in steps_obs]),
        None if steps_obs[0].messages is None else np.concatenate([o.messages for o in steps_obs]),
        None if steps_obs[0].position is None else np.concatenate([o.position for o in steps_obs]),
        None if steps_obs[0].goal is None else np.concatenate([o.goal for o in steps_obs]),
    )
    batches = team_inputs(
        len(policies),
        whole,
        size,
        np.concatenate([~active[copies] for active in rollout.active]),
        np.concatenate([moves[copies] for moves in rollout.last_moves]),
    )
    perceived = shared_perception(policies, batches)
    start = TeamCarry(
        list(rollout.start_hidden), rollout.start_sent, ~rollout.active[0], rollout.last_moves[0]
    ).take(torch.from_numpy(copies))
    ended = np.stack(
        [rollout.terminated[t][copies] | rollout.truncated[t][copies] for t in range(horizon)]
    )
    if all(p.config.core == "none" for p in policies):
        outputs = _decide_at_once(policies, batches, perceived, whole, start, ended)
        return [_time_major(o, horizon) for o in outputs]
    return _decide_step_by_step(policies, batches, perceived, steps_obs, start, ended)


def _decide_at_once(
    policies: nn.ModuleList,
    batches: list[ObservationBatch],
    perceived: list[Perceived],
    whole: BatchObs,
    start: TeamCarry,
    ended: np.ndarray,
) -> list[PolicyOutput]:
    """A feed-forward team's outputs for all T·b rows (time-major), see ``replay``."""
    hidden = [None] * len(policies)
    first = team_decide(policies, batches, hidden, [None] * len(policies), perceived=perceived)
    if whole.messages is None or first[0].message_bits is None:
        return first
    count = len(start.arrived)
    alive = torch.from_numpy(~ended[:-1].reshape(-1)).float()[:, None]  # rows of steps 0..T-2
    sent = []
    for i, out in enumerate(first):
        # before the run's first step nothing was sent: zeros relay the env's all-zero
        # messages as they are, with no sender to reach
        before = torch.zeros_like(out.message_bits[:count]) if start.sent is None else start.sent[i]
        sent.append(torch.cat([before, out.message_bits[:-count] * alive]))
    received = torch.from_numpy(whole.messages).float().transpose(0, 1)  # (N, T·b, N-1, bits)
    return team_decide(policies, batches, hidden, relay(sent, received), perceived=perceived)


def _decide_step_by_step(
    policies: nn.ModuleList,
    batches: list[ObservationBatch],
    perceived: list[Perceived],
    steps_obs: list[BatchObs],
    team: TeamCarry,
    ended: np.ndarray,
) -> list[PolicyOutput]:
    """A recurrent team's outputs, deciding one step at a time (time-major)."""
    count = len(team.arrived)
    steps = []
    for t, obs in enumerate(steps_obs):
        rows = slice(t * count, (t + 1) * count)
        # The recurrent state and the sent bits are the replay's own, with their gradients.
        relayed: list[Tensor | None] = [None] * len(policies)
        if obs.messages is not None and team.sent is not None:
            received = torch.from_numpy(obs.messages).float().transpose(0, 1)
            relayed = list(relay(team.sent, received))
        outputs = team_decide(
            policies,
            [batch.rows(rows) for batch in batches],
            team.hidden,
            relayed,
            perceived=[(readout[rows], loss) for readout, loss in perceived],
        )
        team.remember(outputs, ended[t])
        steps.append(outputs)
    return [time_major([step[i] for step in steps]) for i in range(len(policies))]


def _time_major(out: PolicyOutput, horizon: int) -> PolicyOutput:
    """(T·b, ...) rows → (T, b, ...) for every tensor field but the scalar loss."""
    return PolicyOutput(
        **{
            f.name: v if v is None or v.dim() == 0 else v.unflatten(0, (horizon, -1))
            for f in dataclasses.fields(PolicyOutput)
            for v in [getattr(out, f.name)]
        }
    )


def clipped_surrogate(
    logits: Tensor,
    actions: Tensor,
    old_log_probs: Tensor,
    weights: Tensor,
    clip: float,
    active: Tensor | None = None,
) -> tuple[Tensor, Tensor]:
    """PPO's clipped objective as a loss, and the mean entropy, over (T, B) entries."""
    log_probs = torch.log_softmax(logits, -1)
    taken = log_probs.gather(-1, actions.unsqueeze(-1)).squeeze(-1)
    ratio = (taken - old_log_probs).exp()
    surrogate = torch.minimum(ratio * weights, ratio.clamp(1 - clip, 1 + clip) * weights)
    entropy = -(log_probs.exp() * log_probs).sum(-1)
    return -masked_mean(surrogate, active), masked_mean(entropy, active)


def old_log_probs(logits: Tensor, actions: Tensor) -> Tensor:
    return torch.log_softmax(logits, -1).gather(-1, actions.unsqueeze(-1)).squeeze(-1)


def minibatch_loss(
    policies: nn.ModuleList,
    rollout: Rollout,
    copies: np.ndarray,
    targets: dict[str, Tensor],
    spec: TrainSpec,
    abstraction_coef: float,
    entropy_coef: float | None = None,
) -> tuple[Tensor, dict[str, float]]:
    """The PPO loss of every agent's two networks on the env copies ``copies``; the
    abstraction loss weighs ``abstraction_coef`` (``a3c_config.abstraction_weight``),
    the move entropy ``entropy_coef`` (None: ``spec.a3c.entropy_coef``)."""
    cfg = spec.a3c
    if entropy_coef is None:
        entropy_coef = cfg.entropy_coef
    outputs = replay(policies, rollout, copies, spec.env.size)
    values = torch.stack([values_of_steps(o) for o in outputs], 2)  # (T, b, N, 2)
    adv, returns = targets["weights"][:, copies], targets["returns"][:, copies]
    active = targets["active"][:, copies]
    total, info = torch.zeros(()), {}
    for i, mine in enumerate(outputs):
        weights = adv[..., i, 0]
        policy, entropy = clipped_surrogate(
            mine.move_logits,
            targets["moves"][:, copies, i],
            targets["move_logp"][:, copies, i],
            weights,
            cfg.clip,
            active[..., i],
        )
        value = 0.5 * (returns[..., i, 0] - values[..., i, 0]).square().mean()
        abstraction = mine.abstraction_loss.mean()
        loss = policy + cfg.value_coef * value - entropy_coef * entropy
        loss = loss + abstraction_coef * abstraction
        info |= {
            f"agent{i}_policy": policy.item(),
            f"agent{i}_value": value.item(),
            f"agent{i}_entropy": entropy.item(),
            f"agent{i}_abstraction": abstraction.item(),
        }
        if mine.message_logits is not None:
            weights = adv[..., i, 1]
            m_policy, m_entropy = clipped_surrogate(
                mine.message_logits,
                targets["symbols"][:, copies, i],
                targets["symbol_logp"][:, copies, i],
                weights,
                cfg.clip,
            )
            m_value = 0.5 * (returns[..., i, 1] - values[..., i, 1]).square().mean()
            loss = loss + m_policy + cfg.value_coef * m_value - cfg.message_entropy_coef * m_entropy
            info[f"agent{i}_message_entropy"] = m_entropy.item()
            loss = loss - channel_bonuses(cfg, mine, active[..., i], info, f"agent{i}_")
        total = total + loss
    info["total"] = total.item()
    return total, info


def rollout_targets(
    rollout: Rollout, last: list[PolicyOutput], state: WorkerState, spec: TrainSpec
) -> dict[str, Tensor]:
    """Actor weights, returns, actions and the behaviour policy's log-probabilities."""
    values = torch.stack([values_of(outputs) for outputs in rollout.outputs])
    adv = rollout_advantages(rollout, values, values_of(last), spec)
    active = torch.from_numpy(np.stack(rollout.active))
    moves = torch.stack(rollout.moves)  # (T, B, N)
    move_logits = torch.stack(
        [torch.stack([o.move_logits for o in out], 1) for out in rollout.outputs]
    )
    targets = {
        "weights": scale_advantages(adv, active, state, spec.a3c.advantage_norm),
        "returns": adv + values,
        "moves": moves,
        "move_logp": old_log_probs(move_logits, moves),
        "active": active,
    }
    if rollout.outputs[0][0].message_logits is not None:
        symbols = torch.stack(
            [torch.stack([o.message_symbol for o in out], 1) for out in rollout.outputs]
        )
        logits = torch.stack(
            [torch.stack([o.message_logits for o in out], 1) for out in rollout.outputs]
        )
        targets |= {"symbols": symbols, "symbol_logp": old_log_probs(logits, symbols)}
    return targets


def ppo_rollout(
    local: nn.ModuleList,
    env: BatchGridWorld,
    state: WorkerState,
    spec: TrainSpec,
    step: Callable[[], float],
) -> tuple[Rollout, dict[str, float]]:
    """Collect one rollout and make ``epochs × minibatches`` updates from it.

    ``step()`` is called after each minibatch's backward pass: it applies ``local``'s
    gradients (to the shared optimizer, in A3C's workers) and returns the gradient norm.
    """
    cfg = spec.a3c
    state.detach()
    with torch.no_grad():
        rollout = collect(local, env, state, cfg.t_max)
        last = state.team.act(local, state.obs, spec.env.size)
    targets = rollout_targets(rollout, last, state, spec)
    rng = np.random.default_rng(int(torch.randint(0, 2**31, ()).item()))
    info: dict[str, float] = {}
    with frozen_statistics(local):  # replays use the statistics at the rollout's end
        for _ in range(cfg.epochs):
            for copies in np.array_split(rng.permutation(env.num_envs), cfg.minibatches):
                loss, info = minibatch_loss(
                    local,
                    rollout,
                    np.sort(copies),
                    targets,
                    spec,
                    abstraction_weight(cfg, state.global_step),
                    entropy_weight(cfg, state.progress),
                )
                local.zero_grad(set_to_none=True)
                loss.backward()
                info["grad_norm"] = step()
    return rollout, info
