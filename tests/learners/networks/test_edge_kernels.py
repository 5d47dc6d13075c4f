"""The fused edge kernels give the torch path's values and gradients (``learners.networks.edge_kernels``)."""

from __future__ import annotations

import copy

import numpy as np
import pytest
import torch

from learners.networks import edge_kernels
from learners.networks.abstractors import KeptEdges, MLPAbstractor, edge_index
from learners.networks.observations import ObservationBatch
from learners.networks.policy import AgentPolicy, PolicyConfig
from learners.networks.rgcn import RGCN
from mjnav.world.graph import node_features, view_adjacency

torch.set_num_threads(1)
VIEW = 5


def _views(batch: int, seed: int, dtype: torch.dtype) -> tuple[torch.Tensor, torch.Tensor]:
    rng = np.random.default_rng(seed)
    tiles = rng.integers(0, 4, size=(batch, VIEW, VIEW))
    tiles[:, VIEW // 2, VIEW // 2] = 4
    features = torch.from_numpy(node_features(tiles)).to(dtype)
    adjacency = torch.from_numpy(view_adjacency(VIEW).astype(np.float64)).to(dtype)
    return features, adjacency


def _pair(bias: float, dtype: torch.dtype) -> tuple[MLPAbstractor, MLPAbstractor]:
    torch.manual_seed(0)
    fused = MLPAbstractor(8, 14).to(dtype)
    with torch.no_grad():
        fused.out.bias.fill_(bias)
    reference = copy.deepcopy(fused)
    reference.fused = False
    return fused, reference


# Training at bias -4.5: ~1% of the scored edges kept, so a node's ~100 edges all drop
# about a third of the time, and both branches of the node removal run. Greedy eval at
# 0: the sign of each score decides.
@pytest.mark.parametrize(("training", "bias"), [(True, -4.5), (False, 0.0)])
def test_fused_abstractor_equals_the_torch_path_with_its_gradients(training, bias):
    features, adjacency = _views(6, 0, torch.float64)
    h = torch.randn(
        6, VIEW * VIEW, 8, dtype=torch.float64, generator=torch.Generator().manual_seed(1)
    )
    results = []
    for abstractor in _pair(bias, torch.float64):
        abstractor.train(training)
        abstractor.greedy = not training
        x = h.clone().requires_grad_()
        out = abstractor(x, adjacency, features, torch.Generator().manual_seed(2))
        weights = torch.randn(
            out.edges.weight.shape, dtype=x.dtype, generator=torch.Generator().manual_seed(3)
        )
        mask_weights = torch.randn(
            out.node_mask.shape, dtype=x.dtype, generator=torch.Generator().manual_seed(4)
        )
        objective = (out.edges.weight * weights).sum() + (out.node_mask * mask_weights).sum()
        grads = []
        if training:  # greedy, the keep decisions are hard thresholds: no gradient
            (objective + 3.0 * out.loss).backward()
            grads = [x.grad] + [p.grad for p in abstractor.parameters()]
        results.append((out, grads))
    (fast, fast_grads), (ref, ref_grads) = results
    assert fast.edges.mixing is not None and ref.edges.mixing is None
    assert torch.equal(fast.edges.weight, ref.edges.weight)
    assert torch.equal(fast.node_mask, ref.node_mask)
    if training:  # some nodes removed, not all
        assert 0 < (ref.node_mask == 0).sum().item() < ref.node_mask.numel() - 6
    torch.testing.assert_close(fast.loss, ref.loss)
    for a, b in zip(fast_grads, ref_grads, strict=True):
        assert b.abs().sum() > 0
        torch.testing.assert_close(a, b)


def test_fused_abstractor_draws_the_same_noise_as_the_torch_path():
    features, adjacency = _views(4, 5, torch.float32)
    h = torch.randn(4, VIEW * VIEW, 8, generator=torch.Generator().manual_seed(6))
    fused, reference = _pair(0.0, torch.float32)
    a = fused(h, adjacency, features, torch.Generator().manual_seed(7))
    b = reference(h, adjacency, features, torch.Generator().manual_seed(7))
    c = fused(h, adjacency, features, torch.Generator().manual_seed(8))
    assert torch.equal(a.edges.weight, b.edges.weight)
    assert not torch.equal(a.edges.weight, c.edges.weight)


def _kept_weights(batch: int, edges: int, seed: int, dtype: torch.dtype) -> torch.Tensor:
    """Per view: a random 0/1 mask (some nodes lose every edge), fractional weights in
    [0, 1.5) (degrees under, at and over 1, the clamp of 1 / max(c, 1)), all ones."""
    generator = torch.Generator().manual_seed(seed)
    weight = torch.rand(batch, edges, dtype=dtype, generator=generator)
    weight[0] = (weight[0] > 0.8).to(dtype)
    weight[1] *= 1.5
    weight[2] = 1.0
    return weight


@pytest.mark.parametrize("view", [5, 7, 9, 11])
@pytest.mark.parametrize("relations", ["all14", "local8"])
@pytest.mark.parametrize("dtype", [torch.float32, torch.float64])
def test_fused_message_sum_equals_the_torch_path(view, relations, dtype):
    adjacency = torch.from_numpy(view_adjacency(view, relations).astype(np.float64)).to(dtype)
    r, n = adjacency.shape[0], view * view
    edges = edge_index(adjacency)
    weight = _kept_weights(4, len(edges.mixing_node), view, dtype)
    torch.manual_seed(0)
    layer = RGCN(8, 8, r, num_layers=1, num_bases=3, residual=True, norm=True).to(dtype)
    h = torch.randn(4, n, 8, dtype=dtype, generator=torch.Generator().manual_seed(11))
    target = torch.randn(4, n, 8, dtype=dtype, generator=torch.Generator().manual_seed(12))
    results = []
    for mixing in (edges.mixing, None):
        w = weight.clone().requires_grad_()
        x = h.clone().requires_grad_()
        kept = KeptEdges(
            edges.mixing_node, edges.mixing_neighbour, edges.mixing_relation, w, n, r, mixing
        )
        layer.zero_grad()
        out = layer(x, kept)
        (out * target).sum().backward()
        grads = [p.grad.clone() for p in layer.parameters()]
        results.append([out.detach(), w.grad, x.grad, *grads])
    tolerance = {} if dtype == torch.float32 else {"rtol": 1e-12, "atol": 1e-12}
    for a, b in zip(*results, strict=True):
        assert b.abs().sum() > 0
        torch.testing.assert_close(a, b, **tolerance)


def test_fused_message_sum_without_gradients_equals_the_one_with():
    adjacency = torch.from_numpy(view_adjacency(7).astype(np.float32))
    edges = edge_index(adjacency)
    weight = _kept_weights(3, len(edges.mixing_node), 0, torch.float32)
    layer = RGCN(8, 8, 14, num_layers=1, num_bases=2)
    h = torch.randn(3, 49, 8, generator=torch.Generator().manual_seed(1))
    kept = KeptEdges(
        edges.mixing_node,
        edges.mixing_neighbour,
        edges.mixing_relation,
        weight,
        49,
        14,
        edges.mixing,
    )
    with torch.no_grad():
        fast = layer(h, kept)
    assert torch.equal(fast, layer(h, kept))


def test_message_sum_passes_gradcheck():
    _, adjacency = _views(1, 0, torch.float64)
    edges = edge_index(adjacency)
    generator = torch.Generator().manual_seed(12)
    weight = (
        torch.rand(2, len(edges.mixing_node), dtype=torch.float64, generator=generator) * 0.3 + 0.2
    ).requires_grad_()
    comp = torch.randn(14, 2, dtype=torch.float64, generator=generator, requires_grad=True)
    projected = torch.randn(
        2, 3, VIEW * VIEW, 2, dtype=torch.float64, generator=generator, requires_grad=True
    )
    assert torch.autograd.gradcheck(
        lambda p, w, c: edge_kernels.edge_aggregate(p, w, c, edges.mixing),
        (projected, weight, comp),
    )


def test_edge_scores_pass_gradcheck():
    _, adjacency = _views(1, 0, torch.float64)
    edges = edge_index(adjacency)
    generator = torch.Generator().manual_seed(13)
    shape = (2, VIEW * VIEW, 4)
    target = torch.randn(shape, dtype=torch.float64, generator=generator, requires_grad=True)
    source = torch.randn(shape, dtype=torch.float64, generator=generator, requires_grad=True)
    weight = torch.randn(14, 4, dtype=torch.float64, generator=generator, requires_grad=True)
    bias = torch.randn(14, dtype=torch.float64, generator=generator, requires_grad=True)
    assert torch.autograd.gradcheck(
        lambda t, s, w, b: edge_kernels.edge_scores(t, s, w, b, edges.pairs),
        (target, source, weight, bias),
    )


def test_the_policy_acts_the_same_with_and_without_the_kernels():
    config = PolicyConfig(view=VIEW, hidden=8, num_bases=2, encoder_layers=2, comm_bits=2)
    torch.manual_seed(0)
    fast = AgentPolicy(config)
    slow = copy.deepcopy(fast)
    slow.perception.abstractor.fused = False
    features, _ = _views(5, 14, torch.float32)
    obs = ObservationBatch(features=features, messages=torch.zeros(5, 2), position=None)
    a = fast(obs, generator=torch.Generator().manual_seed(15))
    b = slow(obs, generator=torch.Generator().manual_seed(15))
    torch.testing.assert_close(a.move_logits, b.move_logits)
    torch.testing.assert_close(a.message_logits, b.message_logits)


def test_kernels_only_take_cpu_floating_tensors():
    assert edge_kernels.fused_available(torch.zeros(2), torch.zeros(3))
    assert edge_kernels.fused_available(torch.zeros(2, dtype=torch.float64))
    assert not edge_kernels.fused_available(torch.zeros(2, dtype=torch.float16))
    assert not edge_kernels.fused_available(torch.zeros(2), torch.zeros(2, dtype=torch.float64))
