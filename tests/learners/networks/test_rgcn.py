"""The dense R-GCN against PyTorch Geometric's ``RGCNConv`` and its own contract."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners.networks import rgcn
from learners.networks.rgcn import RGCN, RGCNLayer, normalize_adjacency
from mjnav.world.graph import edge_list, view_adjacency

torch.set_num_threads(1)


def _pyg_twin(layer: RGCNLayer):
    """An ``RGCNConv`` holding exactly the weights of ``layer``."""
    pyg_nn = pytest.importorskip("torch_geometric.nn")
    conv = pyg_nn.RGCNConv(
        layer.in_channels,
        layer.out_channels,
        num_relations=layer.num_relations,
        num_bases=layer.num_bases,
        aggr="mean",
        root_weight=True,
        bias=layer.bias is not None,
    )
    with torch.no_grad():
        conv.weight.copy_(layer.bases)  # both (B, in, out), acting as h @ V
        conv.comp.copy_(layer.comp)  # both (R, B)
        conv.root.copy_(layer.root)
        if layer.bias is not None:
            conv.bias.copy_(layer.bias)
    return conv


@pytest.mark.parametrize(("batch", "nodes", "relations", "bases"), [(3, 9, 4, 2), (2, 12, 6, 6)])
def test_matches_pyg_rgcnconv_on_random_graphs(batch, nodes, relations, bases):
    torch_geometric = pytest.importorskip("torch_geometric")
    torch_geometric.backend.use_segment_matmul = False  # its fused path skips mean re-weighting
    gen = torch.Generator().manual_seed(0)
    adjacency = torch.rand(batch, relations, nodes, nodes, generator=gen) < 0.3
    adjacency[:, 0, 0] = False  # a node with no neighbour under relation 0
    h = torch.randn(batch, nodes, 5, generator=gen)
    torch.manual_seed(1)
    layer = RGCNLayer(5, 7, relations, bases, activation=None)
    with torch.no_grad():
        layer.bias.normal_()
    conv = _pyg_twin(layer)
    edge_index, edge_type = edge_list(adjacency.numpy())
    ours = layer(h, adjacency.float())
    theirs = conv(
        h.reshape(batch * nodes, 5), torch.from_numpy(edge_index), torch.from_numpy(edge_type)
    ).view(batch, nodes, 7)
    assert torch.allclose(ours, theirs, atol=1e-5), (ours - theirs).abs().max()


def test_matches_pyg_on_the_view_graph_with_relu():
    pytest.importorskip("torch_geometric")
    adjacency = torch.from_numpy(view_adjacency(7).astype(np.float32))
    h = torch.randn(2, 49, 7, generator=torch.Generator().manual_seed(3))
    layer = RGCNLayer(7, 16, 14, 4)
    conv = _pyg_twin(layer)
    edge_index, edge_type = edge_list(np.broadcast_to(view_adjacency(7), (2, 14, 49, 49)))
    ours = layer(h, adjacency)  # shared (R, N, N) adjacency broadcasts over the batch
    theirs = torch.relu(
        conv(h.reshape(98, 7), torch.from_numpy(edge_index), torch.from_numpy(edge_type))
    ).view(2, 49, 16)
    assert torch.allclose(ours, theirs, atol=1e-5)


def test_relation_weights_are_the_basis_combination():
    layer = RGCNLayer(3, 4, num_relations=5, num_bases=2)
    expected = torch.einsum("rb,bio->rio", layer.comp, layer.bases)
    assert torch.allclose(layer.relation_weights(), expected)


def test_degree_counts_only_kept_edges_of_a_float_mask():
    adjacency = torch.tensor([[[0.0, 1.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    mask = torch.tensor([[[0.0, 1.0, 0.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]]])
    norm = normalize_adjacency(adjacency * mask)
    assert torch.equal(norm, mask)  # node 0 keeps one of two edges: weight 1/1, not 1/2


def test_stack_shapes_and_gradients_reach_a_mask():
    torch.manual_seed(0)  # the weights and input, whatever ran before
    stack = RGCN(7, 16, num_relations=14, num_layers=8, num_bases=3, out_channels=5)
    assert len(stack.layers) == 8
    assert stack.layers[-1].out_channels == 5
    mask = torch.full((4, 14, 49, 49), 0.5, requires_grad=True)
    adjacency = torch.from_numpy(view_adjacency(7).astype(np.float32)) * mask
    out = stack(torch.randn(4, 49, 7), adjacency)
    assert out.shape == (4, 49, 5)
    out.sum().backward()
    assert mask.grad is not None and mask.grad.abs().sum() > 0


def test_final_activation_off_leaves_raw_outputs():
    stack = RGCN(3, 8, 2, num_layers=2, num_bases=1, final_activation=False)
    assert stack.layers[0].activation == "relu" and stack.layers[1].activation is None


@pytest.mark.parametrize(
    "kwargs",
    [
        {"in_channels": 0},
        {"out_channels": -1},
        {"num_relations": 2.5},
        {"num_bases": 0},
        {"activation": "swish"},
    ],
)
def test_bad_arguments_raise_value_error(kwargs):
    args = {"in_channels": 3, "out_channels": 4, "num_relations": 2, "num_bases": 1, **kwargs}
    with pytest.raises(ValueError, match=next(iter(kwargs))):
        RGCNLayer(**args)


def test_stack_rejects_zero_layers():
    with pytest.raises(ValueError, match="num_layers"):
        RGCN(3, 4, 2, num_layers=0)


def test_forward_rejects_mismatched_shapes():
    layer = RGCNLayer(3, 4, num_relations=2, num_bases=1)
    with pytest.raises(ValueError, match="prepared adjacency"):
        layer(torch.randn(1, 5, 3), torch.ones(1, 3, 5, 5))


def test_repr_names_the_hyperparameters():
    text = repr(RGCNLayer(3, 4, num_relations=2, num_bases=1, bias=False))
    assert "RGCNLayer(3, 4, num_relations=2, num_bases=1, bias=False, activation=relu)" in text


def test_reset_parameters_redraws_weights_and_zeroes_bias():
    layer = RGCNLayer(3, 4, num_relations=2, num_bases=1)
    with torch.no_grad():
        layer.bias.fill_(1.0)
    before = layer.bases.detach().clone()
    layer.reset_parameters()
    assert not torch.equal(before, layer.bases) and torch.all(layer.bias == 0)


def _stack_grads(stack: RGCN, h: torch.Tensor, adjacency: torch.Tensor) -> list[torch.Tensor]:
    x = h.clone().requires_grad_()
    stack.zero_grad()
    out = stack(x, adjacency)
    weights = torch.linspace(-1.0, 1.0, out.numel(), dtype=out.dtype).view_as(out)
    (out * weights).sum().backward()
    return [out.detach(), x.grad, *(p.grad.clone() for p in stack.parameters())]


@pytest.mark.parametrize("view", [5, 7, 9, 11])
@pytest.mark.parametrize("relations", ["all14", "local8"])
def test_shared_graph_stack_equals_the_per_graph_path_whole_and_in_blocks(
    view, relations, monkeypatch
):
    adjacency = torch.from_numpy(view_adjacency(view, relations).astype(np.float64))
    r, n = adjacency.shape[0], view * view
    torch.manual_seed(0)
    stack = RGCN(7, 8, r, num_layers=3, num_bases=2, residual=True, norm=True).double()
    h = torch.randn(5, n, 7, dtype=torch.float64, generator=torch.Generator().manual_seed(1))
    per_graph = _stack_grads(stack, h, adjacency.expand(5, -1, -1, -1))
    monkeypatch.setattr(rgcn, "SHARED_CHUNK", 0)
    whole = _stack_grads(stack, h, adjacency)
    monkeypatch.setattr(rgcn, "SHARED_CHUNK", 2)  # blocks of 2, 2 and 1 views
    blocks = _stack_grads(stack, h, adjacency)
    for a, b, c in zip(whole, blocks, per_graph, strict=True):
        assert c.abs().sum() > 0
        torch.testing.assert_close(a, c, rtol=1e-12, atol=1e-12)
        torch.testing.assert_close(b, c, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("activation", [None, "relu", "tanh"])
@pytest.mark.parametrize("bias", [True, False])
def test_node_major_layer_equals_the_per_graph_layer(activation, bias):
    adjacency = torch.from_numpy(view_adjacency(5, "local8").astype(np.float64))
    torch.manual_seed(0)
    layer = RGCNLayer(6, 4, 8, 3, bias=bias, activation=activation).double()
    if bias:
        with torch.no_grad():
            layer.bias.normal_()
    h = torch.randn(3, 25, 6, dtype=torch.float64, generator=torch.Generator().manual_seed(2))
    target = torch.randn(3, 25, 4, dtype=torch.float64, generator=torch.Generator().manual_seed(3))
    results = []
    for node_major in (True, False):
        x = h.clone().requires_grad_()
        layer.zero_grad()
        if node_major:
            mixed = layer.shared_mixing(normalize_adjacency(adjacency))
            out = layer.propagate_node_major(x.transpose(0, 1), mixed).transpose(0, 1)
        else:
            out = layer(x, adjacency.expand(3, -1, -1, -1))
        (out * target).sum().backward()
        results.append([out.detach(), x.grad, *(p.grad.clone() for p in layer.parameters())])
    for a, b in zip(*results, strict=True):
        torch.testing.assert_close(a, b, rtol=1e-12, atol=1e-12)
