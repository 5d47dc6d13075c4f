"""Running a team of ``AgentPolicy`` networks: one decision step for every agent.

``team_step`` is shared by the A3C workers (batches of env copies, gradients kept) and
by ``PolicyAgent``, the adapter that plays the trained team in
``learners.evaluate.evaluate`` (one env, no gradients). Both feed each receiver the
senders' straight-through bits of the previous step through ``relay``, so that in
training a receiver's loss reaches the sender's message head.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import Tensor, nn

from learners.observations import ObservationBatch, observation_tensors
from learners.policy import AgentPolicy, PolicyOutput, relay, sample_moves, set_greedy
from mjnav.batch import BatchObs


def team_step(
    policies: Sequence[AgentPolicy] | nn.ModuleList,
    obs: BatchObs,
    hidden: Sequence[Tensor | None],
    sent_bits: Sequence[Tensor] | None,
    size: tuple[int, int],
    generator: torch.Generator | None = None,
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
    batches = []
    for i in range(len(policies)):
        agent_obs: dict[str, np.ndarray] = {"tiles": obs.tiles[:, i]}
        if obs.messages is not None:
            agent_obs["messages"] = obs.messages[:, i]
        if obs.position is not None:
            agent_obs["position"] = obs.position[:, i]
        if arrived is not None:
            agent_obs["arrived"] = arrived[:, i]
        if last_moves is not None:
            agent_obs["last_move"] = last_moves[:, i]
        batch = observation_tensors(agent_obs, size)
        agent = torch.zeros(len(batch), len(policies))
        agent[:, i] = 1.0
        batches.append(dataclasses.replace(batch, agent=agent))
    if len(policies) > 1 and all(p is policies[0] for p in policies):
        return _shared_step(policies[0], batches, hidden, relayed, generator)
    return [policy(batch, hidden[i], messages=relayed[i], generator=generator)
            for i, (policy, batch) in enumerate(zip(policies, batches, strict=True))]  # fmt: skip


def _cat(parts: Sequence[Tensor | None]) -> Tensor | None:
    return None if parts[0] is None else torch.cat(list(parts))  # type: ignore[arg-type]


def _shared_step(
    policy: AgentPolicy, batches: list[ObservationBatch], hidden: Sequence[Tensor | None],
    relayed: Sequence[Tensor | None], generator: torch.Generator | None,
) -> list[PolicyOutput]:  # fmt: skip
    """One forward of a shared policy over the whole team (agent-major), split per agent."""
    n, size = len(batches), len(batches[0])
    team = ObservationBatch(*(_cat([getattr(b, f.name) for b in batches])
                              for f in dataclasses.fields(ObservationBatch)))  # fmt: skip
    if any(h is None for h in hidden) and not all(h is None for h in hidden):
        hidden = [policy.initial_state(size) if h is None else h for h in hidden]
    if any(m is None for m in relayed) and not all(m is None for m in relayed):
        raise ValueError("relayed messages must be given for every agent or for none")
    out = policy(team, _cat(hidden), messages=_cat(relayed), generator=generator)
    split = {f.name: getattr(out, f.name) for f in dataclasses.fields(PolicyOutput)}
    per_agent = {k: v.chunk(n) if isinstance(v, Tensor) and v.dim() > 0 else [v] * n
                 for k, v in split.items()}  # fmt: skip
    return [PolicyOutput(**{k: v[i] for k, v in per_agent.items()}) for i in range(n)]


def stack_observations(
    observations: dict[str, dict[str, np.ndarray]], agents: Sequence[str]
) -> BatchObs:
    """A PettingZoo observation dict as a batch of one copy."""

    def stacked(key: str) -> np.ndarray | None:
        if key not in observations[agents[0]]:
            return None
        return np.stack([observations[a][key] for a in agents])[None]

    tiles = stacked("tiles")
    assert tiles is not None
    return BatchObs(tiles, stacked("messages"), stacked("position"))


class PolicyAgent:
    """The trained team as a ``learners.evaluate.EpisodePolicy`` (one env).

    Args:
        policies: one ``AgentPolicy`` per agent, in eval mode.
        agents: the env's agent names, in policy order.
        size: maze (H, W).
        greedy: take the most likely move, message symbol and abstraction instead of
            sampling them (``learners.policy.set_greedy``).
        generator: drives the sampling when not greedy.
    """

    def __init__(
        self,
        policies: Sequence[AgentPolicy] | nn.ModuleList,
        agents: Sequence[str],
        size: tuple[int, int],
        greedy: bool = False,
        generator: torch.Generator | None = None,
    ):
        self.policies = policies
        self.agents = list(agents)
        self.size = size
        self.greedy = greedy
        self.generator = generator
        self.reset(None, {})

    def reset(self, layout: Any, infos: dict[str, dict[str, Any]]) -> None:
        set_greedy(self.policies, self.greedy)  # per episode: the policies may be shared
        self.hidden = [p.initial_state(1) for p in self.policies]
        self.sent: list[Tensor] | None = None
        self.last_moves = np.full((1, len(self.policies)), -1)

    @torch.no_grad()
    def act(
        self, observations: dict[str, dict[str, np.ndarray]], infos: dict[str, dict[str, Any]]
    ) -> dict[str, Any]:
        obs = stack_observations(observations, self.agents)
        arrived = np.array(
            [[bool(infos.get(a, {}).get("reached_goal", False)) for a in self.agents]]
        )
        outputs = team_step(self.policies, obs, self.hidden, self.sent, self.size, self.generator,
                            arrived, self.last_moves)  # fmt: skip
        self.hidden = [out.hidden for out in outputs]
        actions: dict[str, Any] = {}
        for i, (agent, out) in enumerate(zip(self.agents, outputs, strict=True)):
            if self.greedy:
                move = int(out.move_logits.argmax(-1).item())
            else:
                move = int(sample_moves(out.move_logits, self.generator).item())
            actions[agent] = {"move": move}
            self.last_moves[0, i] = move
            if out.message_bits is not None:
                actions[agent]["message"] = out.message_bits[0].numpy().astype(np.uint8)
        if outputs[0].message_bits is not None:
            self.sent = [out.message_bits for out in outputs]
        return actions
