"""Running a team of ``AgentPolicy`` networks: one decision step for every agent.

The one step loop of every caller: ``TeamCarry`` holds what a team carries from one
decision step to the next (recurrent state, the bits it sent, who has arrived, the
last moves), ``TeamCarry.act`` runs ``team_step`` on it, ``choose_moves`` picks the
moves and ``TeamCarry.advance`` moves it on past the env step, starting the copies
whose episode ended from zeros. The training rollouts (``learners.training.worker``),
PPO's replay, the batch evaluation (``learners.evaluation.batch``) and the one-env
``learners.evaluation.agent.PolicyAgent`` all step through it.

``team_step`` feeds each receiver the senders' straight-through bits of the previous
step through ``relay``, so that in training a receiver's loss reaches the sender's
message head.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import torch
from torch import Tensor, nn

from learners.networks.noise import Noise
from learners.networks.observations import ObservationBatch, observation_tensors
from learners.networks.policy import AgentPolicy, PolicyOutput, relay, sample_moves
from mjnav.envs.batch import BatchObs


def team_step(
    policies: Sequence[AgentPolicy] | nn.ModuleList,
    obs: BatchObs,
    hidden: Sequence[Tensor | None],
    sent_bits: Sequence[Tensor] | None,
    size: tuple[int, int],
    generator: Noise = None,
    arrived: np.ndarray | None = None,
    last_moves: np.ndarray | None = None,
) -> list[PolicyOutput]:
    """Every agent's ``PolicyOutput`` for a batch of copies.

    Args:
        policies: one per agent.
        obs: the batch backend's observations, agent-major inside each copy.
        hidden: per agent recurrent state (B, networks·core) or None.
        sent_bits: per agent (B, bits) bits sent on the previous step, zeroed for copies
            that started a new episode; None on the first step (then ``obs.messages``,
            all zeros, is read as is).
        size: maze (H, W), to scale positions.
        arrived: bool (B, N) agents already waiting on the goal; None: nobody has.
        last_moves: int (B, N) every agent's previous move, -1 where an episode has just
            begun; None: the first step everywhere (policies with ``observe_last_move``
            then read no previous move).
    """
    relayed: list[Tensor | None] = [None] * len(policies)
    if obs.messages is not None and sent_bits is not None:
        received = torch.from_numpy(obs.messages).float().transpose(0, 1)  # (N, B, N-1, bits)
        relayed = list(relay(sent_bits, received))
    batches = team_inputs(len(policies), obs, size, arrived, last_moves)
    return team_decide(policies, batches, hidden, relayed, generator)


def team_inputs(
    n_agents: int,
    obs: BatchObs,
    size: tuple[int, int],
    arrived: np.ndarray | None = None,
    last_moves: np.ndarray | None = None,
) -> list[ObservationBatch]:
    """Every agent's ``ObservationBatch`` of ``obs`` (arguments as ``team_step``'s)."""
    batches = []
    for i in range(n_agents):
        agent_obs: dict[str, np.ndarray] = {"tiles": obs.tiles[:, i]}
        if obs.messages is not None:
            agent_obs["messages"] = obs.messages[:, i]
        if obs.position is not None:
            agent_obs["position"] = obs.position[:, i]
        if obs.goal is not None:
            agent_obs["goal"] = obs.goal[:, i]
        if arrived is not None:
            agent_obs["arrived"] = arrived[:, i]
        if last_moves is not None:
            agent_obs["last_move"] = last_moves[:, i]
        batch = observation_tensors(agent_obs, size)
        agent = torch.zeros(len(batch), n_agents)
        agent[:, i] = 1.0
        batches.append(dataclasses.replace(batch, agent=agent))
    return batches


Perceived = tuple[Tensor, Tensor]
"""One agent's perception of a batch: readout (B, F) and abstraction loss (scalar)."""


def team_decide(
    policies: Sequence[AgentPolicy] | nn.ModuleList,
    batches: list[ObservationBatch],
    hidden: Sequence[Tensor | None],
    relayed: Sequence[Tensor | None],
    generator: Noise = None,
    perceived: Sequence[Perceived] | None = None,
) -> list[PolicyOutput]:
    """Every agent's output for its batch, the received messages already relayed.

    ``perceived`` (per agent, for the same rows): the perception already computed, e.g.
    for many steps at once (``AgentPolicy.decide``); None computes it here."""
    if len(policies) > 1 and all(p is policies[0] for p in policies):
        return _shared_step(policies[0], batches, hidden, relayed, generator, perceived)
    if perceived is None:
        return [
            policy(batch, hidden[i], messages=relayed[i], generator=generator)
            for i, (policy, batch) in enumerate(zip(policies, batches, strict=True))
        ]
    return [
        policy.decide(batch, *perceived[i], hidden[i], messages=relayed[i], generator=generator)
        for i, (policy, batch) in enumerate(zip(policies, batches, strict=True))
    ]


def shared_perception(
    policies: Sequence[AgentPolicy] | nn.ModuleList, batches: list[ObservationBatch]
) -> list[Perceived]:
    """Every agent's perception of its batch; a shared policy sees the team as one batch
    (one abstraction loss for the team, as in ``team_step``)."""
    if len(policies) > 1 and all(p is policies[0] for p in policies):
        readout, loss = policies[0].perception(torch.cat([b.features for b in batches]))
        return [(part, loss) for part in readout.chunk(len(batches))]
    return [policy.perception(b.features) for policy, b in zip(policies, batches, strict=True)]


def _cat(parts: Sequence[Tensor | None]) -> Tensor | None:
    return None if parts[0] is None else torch.cat(list(parts))  # type: ignore[arg-type]


def _shared_step(
    policy: AgentPolicy,
    batches: list[ObservationBatch],
    hidden: Sequence[Tensor | None],
    relayed: Sequence[Tensor | None],
    generator: Noise,
    perceived: Sequence[Perceived] | None = None,
) -> list[PolicyOutput]:
    """One forward of a shared policy over the whole team (agent-major), split per agent."""
    n, size = len(batches), len(batches[0])
    team = ObservationBatch(
        *(_cat([getattr(b, f.name) for b in batches]) for f in dataclasses.fields(ObservationBatch))
    )
    if any(h is None for h in hidden) and not all(h is None for h in hidden):
        hidden = [policy.initial_state(size) if h is None else h for h in hidden]
    if any(m is None for m in relayed) and not all(m is None for m in relayed):
        raise ValueError("relayed messages must be given for every agent or for none")
    if perceived is None:
        out = policy(team, _cat(hidden), messages=_cat(relayed), generator=generator)
    else:
        readout = torch.cat([p[0] for p in perceived])
        out = policy.decide(
            team, readout, perceived[0][1], _cat(hidden), _cat(relayed), generator=generator
        )
    split = {f.name: getattr(out, f.name) for f in dataclasses.fields(PolicyOutput)}
    per_agent = {
        k: v.chunk(n) if isinstance(v, Tensor) and v.dim() > 0 else [v] * n
        for k, v in split.items()
    }
    return [PolicyOutput(**{k: v[i] for k, v in per_agent.items()}) for i in range(n)]


def choose_moves(
    outputs: Sequence[PolicyOutput], greedy: bool = False, generator: Noise = None
) -> Tensor:
    """int64 (B, N): every agent's move, the most likely (``greedy``) or sampled with
    ``generator`` (torch's global generator when None), agent by agent."""
    if greedy:
        return torch.stack([o.move_logits.argmax(-1) for o in outputs], 1)
    return torch.stack([sample_moves(o.move_logits, generator) for o in outputs], 1)


def sent_bits(outputs: Sequence[PolicyOutput]) -> np.ndarray | None:
    """uint8 (B, N, bits): the bits every agent sends, for the env; None without a channel."""
    if outputs[0].message_bits is None:
        return None
    return torch.stack([o.message_bits for o in outputs], 1).detach().numpy().astype(np.uint8)


@dataclass
class TeamCarry:
    """What a team carries from one decision step to the next, for B copies."""

    hidden: list[Tensor | None]
    """Per agent (B, networks·core) recurrent state, or None without a core."""
    sent: list[Tensor] | None
    """Per agent (B, bits) straight-through bits sent on the last step; None before the
    first step (the env's all-zero messages are read as they are)."""
    arrived: np.ndarray
    """bool (B, N): agents already waiting on the goal."""
    last_moves: np.ndarray
    """int (B, N): every agent's previous move, -1 where an episode has just begun."""

    @classmethod
    def start(cls, policies: Sequence[AgentPolicy] | nn.ModuleList, copies: int) -> TeamCarry:
        n = len(policies)
        return cls(
            [p.initial_state(copies) for p in policies],
            None,
            np.zeros((copies, n), bool),
            np.full((copies, n), -1),
        )

    def take(self, index: Tensor) -> TeamCarry:
        """The carry of the copies in ``index``."""
        pick = index.numpy()
        return TeamCarry(
            [None if h is None else h[index] for h in self.hidden],
            None if self.sent is None else [s[index] for s in self.sent],
            self.arrived[pick],
            self.last_moves[pick],
        )

    def act(
        self,
        policies: Sequence[AgentPolicy] | nn.ModuleList,
        obs: BatchObs,
        size: tuple[int, int],
        generator: Noise = None,
    ) -> list[PolicyOutput]:
        """Every agent's output for ``obs`` from this carry (``team_step``)."""
        return team_step(
            policies, obs, self.hidden, self.sent, size, generator, self.arrived, self.last_moves
        )

    def advance(
        self,
        outputs: Sequence[PolicyOutput],
        moves: np.ndarray,
        ended: np.ndarray,
        reached: np.ndarray,
        index: Tensor | None = None,
    ) -> None:
        """Move on past an env step.

        Args:
            outputs: the step's outputs, for every copy or (``index``) for those in it.
            moves: int (B, N) the moves the env took, every copy.
            ended: bool (B,) copies whose episode ended at this step: they start the
                next one from zero state, no sent bits, nobody arrived, no last move.
            reached: bool (B, N) agents on the goal after the step.
        """
        self.remember(outputs, ended, index)
        self.arrived = reached & ~ended[:, None]
        self.last_moves = np.where(ended[:, None], -1, moves)

    def remember(
        self, outputs: Sequence[PolicyOutput], ended: np.ndarray, index: Tensor | None = None
    ) -> None:
        """Keep the outputs' recurrent state and sent bits (zeros where ``ended``)."""
        alive = torch.from_numpy(~ended).float()[:, None]
        copies = len(ended)

        def merged(old: Tensor | None, new: Tensor) -> Tensor:
            if index is None:
                return new * alive
            base = torch.zeros(copies, *new.shape[1:], dtype=new.dtype) if old is None else old
            return base.index_copy(0, index, new) * alive

        self.hidden = [
            None if o.hidden is None else merged(h, o.hidden)
            for h, o in zip(self.hidden, outputs, strict=True)
        ]
        if outputs[0].message_bits is not None:
            old = self.sent or [None] * len(outputs)
            self.sent = [merged(s, o.message_bits) for s, o in zip(old, outputs, strict=True)]

    def detach(self) -> None:
        """Cut the graph at a rollout boundary (truncated backpropagation)."""
        self.hidden = [None if h is None else h.detach() for h in self.hidden]
        self.sent = None if self.sent is None else [s.detach() for s in self.sent]
