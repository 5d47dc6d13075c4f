"""Graph abstractors: the MLP keeps the agent's own edges and its loss is Σ_r ‖A_r‖_F;
the RGAE learns to reconstruct; ``none`` passes the graph through."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from learners.abstractors import (
    MLPAbstractor,
    NoAbstractor,
    RGAEAbstractor,
    frobenius_loss,
    make_abstractor,
)
from mjnav.graph import node_features, view_adjacency

torch.set_num_threads(1)
VIEW, CENTRE = 5, 12  # a 5×5 view keeps the tests fast; the agent is node 25 // 2


@pytest.fixture
def graph():
    rng = np.random.default_rng(0)
    tiles = rng.integers(0, 4, size=(3, VIEW, VIEW))
    tiles[:, VIEW // 2, VIEW // 2] = 4
    features = torch.from_numpy(node_features(tiles))
    adjacency = torch.from_numpy(view_adjacency(VIEW).astype(np.float32))
    h = torch.randn(3, VIEW * VIEW, 8, generator=torch.Generator().manual_seed(0))
    return h, adjacency, features


def _dropping_everything() -> MLPAbstractor:
    abstractor = MLPAbstractor(8, 14)
    with torch.no_grad():
        abstractor.out.bias.fill_(-100.0)  # every free edge scores "drop"
    return abstractor


def test_mlp_always_keeps_edges_touching_the_own_node(graph):
    h, adjacency, features = graph
    out = _dropping_everything()(h, adjacency, features, torch.Generator().manual_seed(0))
    own = torch.zeros_like(adjacency, dtype=torch.bool)
    own[:, CENTRE, :] = own[:, :, CENTRE] = True
    expected = adjacency * own
    assert torch.equal(out.adjacency.detach(), expected.expand_as(out.adjacency))


def test_mlp_nodes_without_edges_leave_the_readout(graph):
    h, adjacency, features = graph
    abstractor = _dropping_everything()
    out = abstractor(h, adjacency, features, torch.Generator().manual_seed(0))
    # Every node of the view is related to the centre by some relation, so all stay...
    assert torch.equal(out.node_mask, torch.ones(3, VIEW * VIEW))
    # ...until the graph has relations that leave some of them unconnected.
    local = adjacency.clone()
    local[8:] = 0  # only the 8 local relations: the centre reaches its 8 neighbours
    out = abstractor(h, local, features, torch.Generator().manual_seed(0))
    kept_nodes = out.node_mask[0].nonzero().flatten().tolist()
    assert kept_nodes == [6, 7, 8, 11, 12, 13, 16, 17, 18]


def test_mlp_loss_is_the_sum_of_frobenius_norms(graph):
    h, adjacency, features = graph
    out = MLPAbstractor(8, 14)(h, adjacency, features, torch.Generator().manual_seed(1))
    kept = out.adjacency.detach()
    expected = np.mean(
        [sum(np.sqrt((kept[b, r].numpy() ** 2).sum()) for r in range(14)) for b in range(3)]
    )
    assert out.loss.item() == pytest.approx(expected, rel=1e-6)
    assert frobenius_loss(torch.ones(1, 2, 3, 3)).item() == pytest.approx(6.0)


def test_mlp_mask_is_hard_and_its_loss_reaches_the_scorer(graph):
    h, adjacency, features = graph
    abstractor = MLPAbstractor(8, 14)
    out = abstractor(h, adjacency, features, torch.Generator().manual_seed(2))
    assert set(out.adjacency.detach().unique().tolist()) <= {0.0, 1.0}
    out.loss.backward()
    assert abstractor.out.weight.grad.abs().sum() > 0


def test_mlp_sampling_follows_its_generator_and_eval_is_deterministic(graph):
    h, adjacency, features = graph
    abstractor = MLPAbstractor(8, 14)
    a = abstractor(h, adjacency, features, torch.Generator().manual_seed(3)).adjacency
    b = abstractor(h, adjacency, features, torch.Generator().manual_seed(3)).adjacency
    assert torch.equal(a, b)
    abstractor.eval()
    c = abstractor(h, adjacency, features, torch.Generator().manual_seed(4)).adjacency
    d = abstractor(h, adjacency, features, torch.Generator().manual_seed(5)).adjacency
    assert torch.equal(c, d)


def test_rgae_reconstruction_loss_falls_on_a_fixed_batch(graph):
    h, adjacency, features = graph
    torch.manual_seed(0)
    rgae = RGAEAbstractor(8, 14, latent=6)
    optimizer = torch.optim.Adam(rgae.parameters(), lr=1e-2)
    losses = []
    for _ in range(60):
        loss = rgae(h, adjacency, features).loss
        optimizer.zero_grad()
        loss.backward()
        optimizer.step()
        losses.append(loss.item())
    assert losses[-1] < 0.6 * losses[0], losses[::10]


def test_rgae_hands_on_latents_and_the_unchanged_graph(graph):
    h, adjacency, features = graph
    out = RGAEAbstractor(8, 14, latent=6)(h, adjacency, features)
    assert out.nodes.shape == (3, VIEW * VIEW, 6)
    assert out.adjacency is adjacency
    adjacency_logits, class_logits = RGAEAbstractor(8, 14, latent=6).decode(out.nodes)
    assert adjacency_logits.shape == (3, 14, 25, 25) and class_logits.shape == (3, 25, 5)


def test_none_passes_through(graph):
    h, adjacency, features = graph
    out = NoAbstractor(8)(h, adjacency, features)
    assert out.nodes is h and out.adjacency is adjacency
    assert out.loss.item() == 0.0 and torch.equal(out.node_mask, torch.ones(3, 25))


def test_factory_names_and_errors():
    assert isinstance(make_abstractor("mlp", 8, 14, hidden=4), MLPAbstractor)
    assert isinstance(make_abstractor("rgae", 8, 14, latent=4), RGAEAbstractor)
    with pytest.raises(ValueError, match="'gat'"):
        make_abstractor("gat", 8, 14)
    with pytest.raises(ValueError, match="tau"):
        MLPAbstractor(8, 14, tau=-1.0)
