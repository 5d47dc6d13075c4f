"""The trained team as an episode policy of one PettingZoo env (any backend).

``PolicyAgent`` plays ``AgentPolicy`` networks in ``learners.evaluation.evaluate``,
``mjnav transfer`` and the rollout videos, through the same decision step as
training (``learners.networks.team.TeamCarry``) on a batch of one copy.
"""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np
import torch
from torch import nn

from learners.networks.policy import AgentPolicy, set_greedy
from learners.networks.team import TeamCarry, choose_moves
from mjnav.envs.batch import stack_observations


class PolicyAgent:
    """The trained team as a ``learners.evaluation.evaluate.EpisodePolicy`` (one env).

    Args:
        policies: one ``AgentPolicy`` per agent, in eval mode.
        agents: the env's agent names, in policy order.
        size: maze (H, W).
        greedy: take the most likely move, message symbol and abstraction instead of
            sampling them (``learners.networks.policy.set_greedy``).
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
        self.carry = TeamCarry.start(self.policies, 1)

    @torch.no_grad()
    def act(
        self, observations: dict[str, dict[str, np.ndarray]], infos: dict[str, dict[str, Any]]
    ) -> dict[str, Any]:
        obs = stack_observations([observations], self.agents)
        arrived = np.array(
            [[bool(infos.get(a, {}).get("reached_goal", False)) for a in self.agents]]
        )
        self.carry.arrived = arrived  # the env's word: who waits on the goal
        outputs = self.carry.act(self.policies, obs, self.size, self.generator)
        moves = choose_moves(outputs, self.greedy, self.generator).numpy()
        self.carry.advance(outputs, moves, np.zeros(1, bool), arrived)
        actions: dict[str, Any] = {}
        for i, (agent, out) in enumerate(zip(self.agents, outputs, strict=True)):
            actions[agent] = {"move": int(moves[0, i])}
            if out.message_bits is not None:
                actions[agent]["message"] = out.message_bits[0].numpy().astype(np.uint8)
        return actions
