"""The policy on the ``remote4_star`` graph, whose every edge has an end at the agent's node:
most nodes have one neighbour and most (node, relation) rows are empty."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from learners.networks.abstractors import MLPAbstractor, edge_index
from learners.networks.observations import ObservationBatch
from learners.networks.policy import AgentPolicy, PolicyConfig
from mjnav.world.config import ConfigError
from mjnav.world.graph import agent_node, node_features, view_adjacency

torch.set_num_threads(1)
VIEW = 5


def _views(batch: int, seed: int) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(seed)
    tiles = rng.integers(0, 4, size=(batch, VIEW, VIEW))
    tiles[:, VIEW // 2, VIEW // 2] = 4
    features = torch.from_numpy(node_features(tiles)).double()
    adjacency = torch.from_numpy(view_adjacency(VIEW, "remote4_star").astype(np.float64))
    return features, adjacency


def test_the_mlp_abstractor_has_nothing_to_score_on_a_star_and_keeps_the_agent_alone():
    # Every edge is an agent edge (always kept, but keeping no node alive on its own), so
    # the MLP scores none and every other node leaves: the policy reads the agent's node.
    features, adjacency = _views(4, 0)
    edges = edge_index(adjacency)
    assert edges.scored.numel() == 0 and edges.forced_other.numel() == adjacency.sum()
    torch.manual_seed(0)
    fused = MLPAbstractor(8, 4).double()
    reference = copy.deepcopy(fused)
    reference.fused = False
    h = torch.randn(
        4, VIEW * VIEW, 8, dtype=torch.float64, generator=torch.Generator().manual_seed(1)
    )
    outs = []
    for abstractor in (fused, reference):
        x = h.clone().requires_grad_()
        out = abstractor(x, adjacency, features, torch.Generator().manual_seed(2))
        (out.node_mask.sum() + out.edges.weight.sum() + out.loss).backward()
        outs.append((out, x.grad))
    (fast, fast_grad), (slow, slow_grad) = outs
    assert fast.edges.mixing is not None and slow.edges.mixing is None  # both paths ran
    only_agent = torch.zeros(4, VIEW * VIEW, dtype=torch.float64)
    only_agent[:, agent_node(VIEW)] = 1.0
    for out in (fast, slow):
        assert torch.equal(out.node_mask.detach(), only_agent)
        assert out.edges.weight.sum() == 0 and out.loss.item() < 1e-5
    torch.testing.assert_close(fast_grad, slow_grad)


@pytest.mark.parametrize("abstractor", ["none", "rgae"])
def test_the_policy_trains_on_the_star_with_and_without_the_kernels(abstractor):
    config = PolicyConfig(
        view=VIEW,
        relations="remote4_star",
        abstractor=abstractor,
        hidden=8,
        num_bases=2,
        encoder_layers=3,
        comm_bits=2,
        norm=True,
        readout_tiles=True,
    )
    torch.manual_seed(0)
    fast = AgentPolicy(config).double()
    slow = copy.deepcopy(fast)
    assert torch.equal(
        fast.perception.adjacency,
        torch.from_numpy(view_adjacency(VIEW, "remote4_star").astype(np.float64)),
    )
    features, _ = _views(6, 3)
    obs = ObservationBatch(
        features=features, messages=torch.zeros(6, 2, dtype=torch.float64), position=None
    )
    outs = []
    for policy in (fast, slow):
        out = policy(obs, generator=torch.Generator().manual_seed(4))
        (out.move_logits.square().sum() + out.move_value.sum() + out.abstraction_loss).backward()
        grads = [p.grad for p in policy.perception.encoder.parameters()]
        outs.append((out.move_logits.detach(), grads))
    (a, a_grads), (b, b_grads) = outs
    torch.testing.assert_close(a, b)
    assert torch.isfinite(a).all()
    # the encoder learns through the star: its first layer gets a gradient
    assert a_grads[0] is not None and a_grads[0].abs().sum() > 0
    for x, y in zip(a_grads, b_grads, strict=True):
        torch.testing.assert_close(x, y)


@pytest.mark.parametrize("abstractor", ["mlp", "random"])
def test_an_edge_abstractor_on_a_star_is_refused_with_the_reason(abstractor):
    with pytest.raises(ConfigError, match=r"abstractor=.* is invalid.*score\s+nothing"):
        PolicyConfig(view=VIEW, relations="remote4_star", abstractor=abstractor)
