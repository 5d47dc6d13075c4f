"""Controls for the MLP abstractor's mask: the full graph, random masks of its size, the
random-mask abstractor and abstract-then-encode."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from torch import nn

from learners.networks.abstractors import AbstractedGraph, MLPAbstractor, edge_index
from learners.networks.policy import GraphEncoder, PolicyConfig, make_policies
from learners.networks.random_masks import (
    KeepRates,
    MaskControl,
    RandomAbstractor,
    draw_exactly,
    matched_random_mask,
    random_graph,
    set_mask_mode,
)
from mjnav.world.config import ConfigError
from mjnav.world.tiles import N_TILE_CLASSES

CONFIG = PolicyConfig(hidden=8, encoder_layers=1, num_bases=2, readout_tiles=True)


def views(batch: int, seed: int = 0) -> torch.Tensor:
    """(batch, 49, 7) node features: random one-hot tiles, the two flags random."""
    g = torch.Generator().manual_seed(seed)
    classes = torch.randint(0, N_TILE_CLASSES, (batch, 49), generator=g)
    x = torch.zeros(batch, 49, N_TILE_CLASSES + 2)
    x.scatter_(2, classes.unsqueeze(-1), 1.0)
    x[..., N_TILE_CLASSES:] = torch.rand(batch, 49, 2, generator=g)
    return x


def encoder(config: PolicyConfig = CONFIG, keep_bias: float | None = None) -> GraphEncoder:
    torch.manual_seed(0)
    enc = GraphEncoder(config).eval()
    if keep_bias is not None:  # a sparse mask, as the trained MLP's (about 4% of the edges)
        assert isinstance(enc.abstractor, MLPAbstractor)
        nn.init.constant_(enc.abstractor.out.bias, keep_bias)
    return enc


def sampled_graph(enc: GraphEncoder, x: torch.Tensor, seed: int = 1) -> AbstractedGraph:
    h = enc.encoder(x, enc.adjacency)
    return enc.abstractor(h, enc.adjacency, x, torch.Generator().manual_seed(seed))


def rates(graph: AbstractedGraph, adjacency: torch.Tensor) -> tuple[np.ndarray, float, float]:
    """(per-relation edge keep rate, overall edge keep rate, node keep rate) over the batch."""
    dense = graph.dense_adjacency().detach()
    node_mask = graph.node_mask.detach()
    if dense.dim() == 3:
        dense = dense.expand(node_mask.shape[0], -1, -1, -1)
    kept = dense.sum((0, 2, 3)).numpy()
    total = adjacency.sum((1, 2)).numpy() * dense.shape[0]
    return kept / total, float(kept.sum() / total.sum()), float(node_mask.mean())


def like_trained_mlp(adjacency: torch.Tensor, batch: int, seed: int) -> AbstractedGraph:
    """A mask shaped as the trained MLP's (results/paper_abstraction_controls_8m): about
    half the nodes kept, few edges among them (3% of those not at the agent), and every
    edge between the agent and a kept node."""
    g = torch.Generator().manual_seed(seed)
    edges = edge_index(adjacency)
    alive = torch.rand(batch, 49, generator=g) < 0.5
    alive[:, 24] = True
    ends = alive.index_select(1, edges.mixing_node) & alive.index_select(1, edges.mixing_neighbour)
    at_agent = (edges.mixing_node == 24) | (edges.mixing_neighbour == 24)
    keep = ends & (at_agent | (torch.rand(ends.shape, generator=g) < 0.03))
    return random_graph(torch.zeros(batch, 49, 8), adjacency, keep.float(), 14)


@pytest.mark.parametrize("mask", ["mlp, dense", "mlp, sparse", "like the trained mlp"])
def test_random_masks_keep_what_the_mlp_keeps(mask):
    if mask == "like the trained mlp":
        enc = encoder()
        mlp = like_trained_mlp(enc.adjacency, 64, seed=1)
    else:
        enc = encoder(keep_bias=2.0 if mask == "mlp, dense" else -3.0)
        mlp = sampled_graph(enc, views(64))
    random = matched_random_mask(mlp, enc.adjacency, torch.Generator().manual_seed(7))
    mlp_edges, mlp_all, mlp_nodes = rates(mlp, enc.adjacency)
    rnd_edges, rnd_all, rnd_nodes = rates(random, enc.adjacency)
    if mask != "mlp, dense":
        assert mlp_all < 0.1
    if mask == "like the trained mlp":
        assert 0.4 < mlp_nodes < 0.65
    assert np.abs(rnd_edges - mlp_edges).max() < 0.005
    assert abs(rnd_all - mlp_all) < 0.005
    assert abs(rnd_nodes - mlp_nodes) < 0.005
    # a mask, not the MLP's: other edges are kept
    assert not torch.equal(random.edges.weight, mlp.edges.weight)


def test_a_random_mask_keeps_no_edge_of_a_removed_node_and_always_the_agent():
    enc = encoder(keep_bias=-3.0)
    random = matched_random_mask(
        sampled_graph(enc, views(32)), enc.adjacency, torch.Generator().manual_seed(3)
    )
    edges = edge_index(enc.adjacency)
    mask = random.node_mask
    ends = mask.index_select(1, edges.mixing_node) * mask.index_select(1, edges.mixing_neighbour)
    assert torch.all(random.edges.weight <= ends)
    assert torch.all(mask[:, 24] == 1.0)
    assert set(random.edges.weight.unique().tolist()) <= {0.0, 1.0}


def test_the_same_seed_draws_the_same_random_mask():
    enc = encoder(keep_bias=-3.0)
    mlp = sampled_graph(enc, views(8))
    draw = lambda seed: matched_random_mask(  # noqa: E731
        mlp, enc.adjacency, torch.Generator().manual_seed(seed)
    )
    assert torch.equal(draw(5).edges.weight, draw(5).edges.weight)
    assert not torch.equal(draw(5).edges.weight, draw(6).edges.weight)


def test_draw_exactly_takes_the_count_of_each_group_among_the_candidates():
    g = torch.Generator().manual_seed(0)
    group = torch.tensor([0, 1, 0, 1, 0, 2, 1, 0])
    candidate = torch.rand(50, 8, generator=g) < 0.7
    count = torch.randint(0, 4, (50, 3), generator=g)
    keep = draw_exactly(candidate, group, count, g)
    assert torch.all(keep <= candidate)
    for k in range(3):
        available = candidate[:, group == k].sum(1)
        assert torch.equal(keep[:, group == k].sum(1), torch.minimum(count[:, k], available))


def test_mask_all_keeps_every_node_and_the_full_adjacency():
    enc = encoder(keep_bias=-3.0)
    x = views(16)
    control = MaskControl(applicable=True)
    control.mode = "all"
    graph = control(sampled_graph(enc, x), enc.adjacency)
    assert torch.equal(graph.node_mask, torch.ones(16, 49))
    assert torch.equal(graph.dense_adjacency(), enc.adjacency)
    policies = make_policies(CONFIG)
    set_mask_mode(policies, "all")
    counter = KeepRates()
    with counter.watching(policies), torch.no_grad():
        policies[0].perception(x, torch.Generator().manual_seed(0))
    summary = counter.summary()
    assert summary["edges_kept"] == 1.0 and summary["nodes_kept"] == 1.0
    assert set(summary["edges_kept_by_relation"].values()) == {1.0}


def test_the_sampled_mask_is_the_abstractors_own():
    enc = encoder(keep_bias=-3.0)
    x = views(16)
    with torch.no_grad():
        fresh = enc(x, torch.Generator().manual_seed(2))[0]
        set_mask_mode(enc, "random", torch.Generator().manual_seed(0))
        masked = enc(x, torch.Generator().manual_seed(2))[0]
        set_mask_mode(enc, "sampled")
        again = enc(x, torch.Generator().manual_seed(2))[0]
        # the pipeline by hand: encoder, the MLP's sampled mask, post layer, readout
        graph = sampled_graph(enc, x, seed=2)
        z = enc.post(graph.nodes, graph.edges)
        by_hand = enc.read(z, x, graph.node_mask)
    assert torch.equal(fresh, again) and torch.equal(fresh, by_hand)
    assert not torch.equal(fresh, masked)


def test_masks_other_than_sampled_need_an_mlp_abstractor():
    policies = make_policies(dataclasses.replace(CONFIG, abstractor="none"))
    set_mask_mode(policies, "sampled")  # the default is always fine
    with pytest.raises(ValueError, match="mask='random' needs a policy with an MLP abstractor"):
        set_mask_mode(policies, "random")
    with pytest.raises(ValueError, match="mask='some' is invalid: expected one of"):
        set_mask_mode(make_policies(CONFIG), "some")


def test_the_random_abstractor_keeps_its_rates():
    abstractor = RandomAbstractor(8, 14, edge_keep=0.037, node_keep=0.5)
    enc = encoder()
    x = views(400)
    graph = abstractor(torch.zeros(400, 49, 8), enc.adjacency, x, torch.Generator().manual_seed(0))
    _, edges, nodes = rates(graph, enc.adjacency)
    assert edges == pytest.approx(0.037, abs=0.002)
    assert nodes == pytest.approx(0.5 + 0.5 / 49, abs=0.01)  # the agent's node always
    assert graph.loss.item() == 0.0


def test_the_random_and_abstract_first_policies_train():
    for changes in ({"abstractor": "random"}, {"abstract_first": True}):
        torch.manual_seed(0)
        enc = GraphEncoder(dataclasses.replace(CONFIG, **changes)).train()
        readout, loss = enc(views(4), torch.Generator().manual_seed(0))
        (readout.sum() + loss).backward()
        grads = [p.grad for p in enc.parameters() if p.requires_grad]
        assert all(g is not None and torch.isfinite(g).all() for g in grads)
        assert any(g.abs().sum() > 0 for g in grads)


def test_abstract_first_never_encodes_a_removed_node():
    enc = encoder(dataclasses.replace(CONFIG, abstract_first=True, encoder_layers=2), -7.0)
    x = views(8)
    assert enc.embed is not None
    with torch.no_grad():
        graph = enc.abstractor(enc.embed(x), enc.adjacency, x, torch.Generator().manual_seed(4))
        removed = graph.node_mask == 0
        assert removed.any()
        changed = x.clone()
        changed[removed] = torch.rand(int(removed.sum()), x.shape[-1]) + 1.0
        assert torch.equal(enc.encode_kept(x, graph), enc.encode_kept(changed, graph))
        # what reaches the encoder: removed nodes zeroed, none of their edges
        seen: list[tuple] = []
        hook = enc.encoder.register_forward_hook(lambda m, args, out: seen.append(args))
        enc(x, torch.Generator().manual_seed(4))
        hook.remove()
    features, kept = seen[0]
    assert torch.all(features[removed] == 0)
    edges = edge_index(enc.adjacency)
    touches = removed.index_select(1, edges.mixing_node) | removed.index_select(
        1, edges.mixing_neighbour
    )
    assert torch.all(kept.weight[touches] == 0)


@pytest.mark.parametrize(
    ("changes", "match"),
    [
        ({"abstractor": "random", "random_keep": 0.5}, r"random_keep=0\.5 is invalid: expected"),
        ({"abstractor": "random", "random_node_keep": 0.0}, "random_node_keep=0.0 is invalid"),
        ({"random_keep": 0.1}, "random_keep=0.1 is invalid: expected the default 0.037"),
        ({"abstract_first": True, "abstractor": "none"}, "abstract_first=True is invalid"),
    ],
)
def test_bad_control_settings_name_the_value_and_what_was_expected(changes, match):
    with pytest.raises(ConfigError, match=match):
        dataclasses.replace(CONFIG, **changes)
