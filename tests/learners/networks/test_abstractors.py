"""Graph abstractors: the MLP keeps the agent's own edges and its loss is Σ_r ‖A_r‖_F;
the RGAE learns to reconstruct; ``none`` passes the graph through."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch

from learners.networks.abstractors import (
    MLPAbstractor,
    NoAbstractor,
    RGAEAbstractor,
    edge_index,
    frobenius_loss,
    make_abstractor,
    object_bce,
)
from learners.networks.policy import set_greedy
from learners.networks.rgcn import RGCN
from mjnav.world.graph import node_features, view_adjacency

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


def _scoring_everything(bias: float) -> MLPAbstractor:
    abstractor = MLPAbstractor(8, 14)
    with torch.no_grad():
        abstractor.out.weight.zero_()
        abstractor.out.bias.fill_(bias)  # every scored edge: keep (> 0) or drop (< 0)
    return abstractor


def test_mlp_keeping_every_edge_hands_on_the_whole_graph(graph):
    h, adjacency, features = graph
    out = _scoring_everything(100.0)(h, adjacency, features, torch.Generator().manual_seed(0))
    assert torch.equal(out.dense_adjacency().detach(), adjacency.expand_as(out.dense_adjacency()))
    assert torch.equal(out.node_mask, torch.ones(3, VIEW * VIEW))


def test_mlp_nodes_whose_scored_edges_all_drop_are_removed_with_the_agents_edges(graph):
    # With all14 the agent relates to every tile; those always-kept edges must not keep
    # a node alive on their own, or the abstractor could never remove anything.
    h, adjacency, features = graph
    out = _scoring_everything(-100.0)(h, adjacency, features, torch.Generator().manual_seed(0))
    only_agent = torch.zeros(3, VIEW * VIEW)
    only_agent[:, CENTRE] = 1.0
    assert torch.equal(out.node_mask, only_agent)
    assert out.dense_adjacency().detach().sum() == 0  # the centre has no neighbour left


def test_mlp_agent_edges_live_while_their_other_end_does(graph):
    h, adjacency, features = graph
    abstractor = _scoring_everything(100.0)
    local = adjacency.clone()
    local[8:] = 0  # only the 8 local relations
    with torch.no_grad():  # drop every scored edge of node 0 (a corner) only
        abstractor.out.bias.fill_(0.0)
        abstractor.target.bias.zero_()
    scores = torch.full((3, 25, 25, 14), 100.0)
    scores[:, 0, :, :] = scores[:, :, 0, :] = -100.0
    abstractor.edge_scores = lambda _h, edges: scores.flatten(1)[:, edges.scored]  # type: ignore[method-assign]
    out = abstractor(h, local, features, torch.Generator().manual_seed(0))
    assert out.node_mask[:, 0].sum() == 0 and out.node_mask[:, 1:].min() == 1
    assert (
        out.dense_adjacency()[:, :, 0, :].sum() == 0
        and out.dense_adjacency()[:, :, :, 0].sum() == 0
    )
    # The agent's edges to its neighbours (6, 7, 8, 11, 13, 16, 17, 18) are all there.
    own = local[:, CENTRE].expand(3, -1, -1)
    assert torch.equal(out.dense_adjacency()[:, :, CENTRE].detach(), own)


def test_mlp_loss_is_the_sum_of_frobenius_norms(graph):
    h, adjacency, features = graph
    out = MLPAbstractor(8, 14)(h, adjacency, features, torch.Generator().manual_seed(1))
    kept = out.dense_adjacency().detach()
    expected = np.mean(
        [sum(np.sqrt((kept[b, r].numpy() ** 2).sum()) for r in range(14)) for b in range(3)]
    )
    assert out.loss.item() == pytest.approx(expected, rel=1e-6)
    assert frobenius_loss(torch.ones(1, 2, 3, 3)).item() == pytest.approx(6.0)


def test_mlp_mask_is_hard_and_its_loss_reaches_the_scorer(graph):
    h, adjacency, features = graph
    abstractor = MLPAbstractor(8, 14)
    out = abstractor(h, adjacency, features, torch.Generator().manual_seed(2))
    assert set(out.dense_adjacency().detach().unique().tolist()) <= {0.0, 1.0}
    out.loss.backward()
    assert abstractor.out.weight.grad.abs().sum() > 0


def test_mlp_sampling_follows_its_generator_and_greedy_eval_is_deterministic(graph):
    h, adjacency, features = graph
    abstractor = MLPAbstractor(8, 14)
    draw = lambda seed: abstractor(  # noqa: E731
        h, adjacency, features, torch.Generator().manual_seed(seed)
    ).dense_adjacency()
    assert torch.equal(draw(3), draw(3))
    assert not torch.equal(draw(4), draw(5))
    # eval mode samples as in training (the trained policy is what is evaluated) ...
    abstractor.eval()
    assert abstractor.sampling
    assert torch.equal(draw(3), draw(3)) and not torch.equal(draw(4), draw(5))
    # ... and greedy evaluation keeps exactly the edges with a positive score
    set_greedy(abstractor, True)
    assert not abstractor.sampling
    assert torch.equal(draw(4), draw(5))
    abstractor.train()
    assert abstractor.sampling and not torch.equal(draw(4), draw(5))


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


def test_rgae_skips_its_reconstruction_without_gradients(graph):
    h, adjacency, features = graph
    rgae = RGAEAbstractor(8, 14, latent=6)
    trained = rgae(h, adjacency, features)
    assert torch.isfinite(trained.loss) and trained.loss.requires_grad
    assert torch.equal(trained.loss, rgae.reconstruction_loss(trained.nodes, adjacency, features))
    with torch.no_grad():
        acting = rgae(h, adjacency, features)
    assert torch.equal(acting.nodes, trained.nodes.detach())  # the same latents for the policy
    assert torch.isnan(acting.loss)  # not computed: never a silent 0


def _dense_object_bce(rgae: RGAEAbstractor, z, adjacency, features):
    """The RGAE's BCE as written from its definition: the dense target and logits, BCE
    with logits averaged over the off-diagonal pairs."""
    logits, _ = rgae.decode(z)
    target = rgae.object_adjacency(adjacency, features).expand_as(logits)
    off = ~torch.eye(z.shape[1], dtype=torch.bool)
    per_pair = torch.nn.functional.binary_cross_entropy_with_logits(
        logits, target, reduction="none"
    )
    return per_pair[..., off].mean()


@pytest.mark.parametrize("per_graph", [False, True])
def test_rgae_bce_matches_the_dense_definition_in_value_and_gradient(graph, per_graph):
    h, adjacency, features = graph
    torch.manual_seed(1)
    rgae = RGAEAbstractor(8, 14, latent=6)
    z = torch.randn(3, VIEW * VIEW, 6, dtype=torch.float64, requires_grad=True)
    decoder = rgae.relation_decoder.detach().double().requires_grad_()
    rgae = rgae.double()
    rgae.relation_decoder = torch.nn.Parameter(decoder)
    adjacency, features = adjacency.double(), features.double()
    if per_graph:  # a soft per-graph mask on the view graph
        adjacency = adjacency * torch.rand(3, *adjacency.shape, dtype=torch.float64)
    expected = _dense_object_bce(rgae, z, adjacency, features)
    grads = torch.autograd.grad(expected, (z, rgae.relation_decoder))
    fast = object_bce(z, rgae.relation_decoder, adjacency, 1.0 - features[..., 0])
    fast_grads = torch.autograd.grad(fast, (z, rgae.relation_decoder))
    torch.testing.assert_close(fast, expected)
    for got, want in zip(fast_grads, grads, strict=True):
        torch.testing.assert_close(got, want)
    with pytest.raises(ValueError, match=r"expected adjacency \(14, 25, 25\) or \(3, 14"):
        object_bce(z, rgae.relation_decoder, adjacency[..., :24], features[..., 0])
    with pytest.raises(ValueError, match=r"got \(2, 14, 25, 25\)"):  # another batch size
        object_bce(z, rgae.relation_decoder, adjacency.expand(3, 14, 25, 25)[:2], features[..., 0])
    with pytest.raises(ValueError, match=r"expected objects \(3, 25\), got \(3, 24\)"):
        object_bce(z, rgae.relation_decoder, adjacency, features[:, :24, 0])


def test_rgae_target_is_the_objects_graph_and_varies_with_the_view(graph):
    h, adjacency, features = graph
    target = RGAEAbstractor(8, 14, latent=6).object_adjacency(adjacency, features)
    assert not torch.equal(target[0], target[1])  # two different views, two targets
    floor = features[0, :, 0] == 1
    assert target[0][:, floor].sum() == 0 and target[0][:, :, floor].sum() == 0
    objects = ~floor
    assert torch.equal(target[0][:, objects][:, :, objects], adjacency[:, objects][:, :, objects])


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


def test_mlp_scores_on_pairs_equal_the_dense_mlp_on_every_edge(graph):
    h, adjacency, features = graph
    abstractor = MLPAbstractor(8, 14)
    edges = edge_index(adjacency)
    own = abstractor.own(h[:, CENTRE])[:, None]
    pre = (abstractor.target(h) + own)[:, :, None] + abstractor.source(h)[:, None, :]
    dense = abstractor.out(torch.relu(pre)).flatten(1)[:, edges.scored]  # (batch, E)
    assert torch.allclose(abstractor.edge_scores(h, edges), dense, atol=1e-6)


def test_rgcn_on_kept_edges_equals_it_on_the_dense_kept_adjacency(graph):
    h, adjacency, features = graph
    out = MLPAbstractor(8, 14)(h, adjacency, features, torch.Generator().manual_seed(6))
    assert 0 < out.edges.weight.detach().mean() < 1  # some edges dropped, some kept
    weight = out.edges.weight.detach().requires_grad_()
    edges = dataclasses.replace(out.edges, weight=weight)
    layer = RGCN(8, 8, 14, num_layers=1, num_bases=2)
    sparse = layer(h, edges)
    dense_weight = out.edges.weight.detach().requires_grad_()
    dense = layer(h, dataclasses.replace(out.edges, weight=dense_weight).dense())
    assert torch.allclose(sparse, dense, atol=1e-5)
    sparse.square().sum().backward()
    dense.square().sum().backward()
    assert torch.allclose(weight.grad, dense_weight.grad, atol=1e-4)  # through 1/c_{i,r} too


def test_mlp_node_removal_passes_the_policys_gradient_to_the_edge_scores(graph):
    h, adjacency, features = graph
    abstractor = MLPAbstractor(8, 14)
    out = abstractor(h, adjacency, features, torch.Generator().manual_seed(7))
    assert set(out.node_mask.detach().unique().tolist()) <= {0.0, 1.0}
    out.node_mask.sum().backward()  # a loss that depends only on which nodes remain
    assert abstractor.out.weight.grad.abs().sum() > 0
