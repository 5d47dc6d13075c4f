"""Random view-graph masks: controls for what the MLP abstractor's mask does.

Two questions the MLP abstractor's results leave open: does its mask matter at all (an
evaluation with the full graph), and does it matter *which* nodes and edges it keeps, or
only how many (a random mask of the same size)? This module draws the random masks;
``learners.networks.policy.GraphEncoder`` applies them:

- ``matched_random_mask``: an evaluation-time control (``MASK_MODES`` ``random``). It
  replaces the MLP's sampled mask of every view by a random one with exactly the MLP's
  number of kept edges in every relation and its number of kept nodes.
- ``RandomAbstractor`` (``abstractor = "random"``): a trainable variant whose masks are
  random at fixed rates, no learnt scorer and no abstraction loss.

Both draw the same way, nodes first, then edges among them:

1. the view's kept nodes: the agent's own (centre) node, which the MLP never removes,
   and a uniformly random set of the others;
2. its kept edges: per relation, uniformly random among the edges whose two ends are
   kept nodes. The agent's edges are drawn like any other: the MLP keeps them all to
   its kept nodes because they are not scored, but a random mask has no relevance to
   spare them for;
3. the MLP's node rule (``learners.networks.abstractors.MLPAbstractor``): a node stays
   while one of its kept edges does, the agent always; a drawn node left without a kept
   edge is removed. No kept edge touches it, so the edge counts stand.

Why nodes first: the MLP keeps few edges (about 4% of a view's) but half the nodes,
with many edges on each kept node. The same number of edges drawn over the whole view
touches almost every node: the readout, which zeroes removed nodes, would then see most
of the view, and the control would not be a mask of the MLP's size. Drawing the MLP's
number of nodes first, then the edges among them, matches both keep rates view by view
(``tests/learners/networks/test_random_masks.py``).

Randomness: every draw takes an explicit ``torch.Generator`` (or a
``learners.networks.noise.RowNoise``: each view's draws from its row's stream).
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from typing import Any

import torch
from torch import Tensor, nn

from learners.networks.abstractors import AbstractedGraph, KeptEdges, edge_index
from learners.networks.noise import Noise, uniform

MASK_MODES = ("sampled", "all", "random")
"""Evaluation-time masks of a policy with an MLP abstractor: ``sampled`` (its own, as
trained), ``all`` (every node and edge of the view graph kept) and ``random``
(``matched_random_mask``)."""

MLP_EDGE_KEEP = 0.037
"""Fraction of a view's edges the 8M-step MLP policies of Fig. 2 keep with their sampled
masks at the training density 0.15: 0.046, 0.026 and 0.038 for seeds 0, 1 and 2, mean
0.037 (``edges_kept_overall`` of results/paper_fig2_abstraction_8m/runs/mlp/seed_*/
analysis/probes.json, 300 episodes each)."""

MLP_NODE_KEEP = 0.50
"""Fraction of a view's nodes those policies keep: 16.5, 31.5 and 25.1 of 49 removed,
mean 24.4, so 0.50 kept (``nodes_removed_mean`` of the same probes)."""


def draw_exactly(candidate: Tensor, group: Tensor, count: Tensor, generator: Noise) -> Tensor:
    """bool (batch, E): ``count[b, g]`` entries of group g drawn uniformly from the
    ``candidate`` (batch, E) entries of row b (all of them when fewer); ``group`` (E,)."""
    noise = uniform(candidate.shape, generator)
    keys = torch.where(candidate, noise, noise + 2.0)  # candidates come first
    keep = torch.zeros_like(candidate)
    order = torch.argsort(group, stable=True)
    sizes = torch.bincount(group, minlength=count.shape[1]).tolist()
    for g, members in enumerate(torch.split(order, sizes)):
        most = int(count[:, g].max()) if len(members) else 0
        if most == 0:
            continue
        # the smallest keys of the group: a partial sort, not a sort of every edge
        first = keys.index_select(1, members).topk(min(most, len(members)), 1, largest=False)
        wanted = torch.arange(first.indices.shape[1]) < count[:, g : g + 1]
        chosen = members[first.indices]
        keep.scatter_(1, chosen, wanted)  # the groups' members are apart: no overwrite
    return keep & candidate


def prune_nodes(keep: Tensor, node: Tensor, neighbour: Tensor, n: int) -> Tensor:
    """float (batch, N) 0/1: the nodes with a kept edge, and the agent's (N // 2)."""
    ends = torch.cat([node, neighbour])
    kept = keep.new_zeros(keep.shape[0], n).index_add(1, ends, torch.cat([keep, keep], 1))
    alive = (kept > 0).to(keep.dtype)
    alive[:, n // 2] = 1.0
    return alive


def random_graph(h: Tensor, adjacency: Tensor, keep: Tensor, relations: int) -> AbstractedGraph:
    """The ``AbstractedGraph`` of 0/1 kept edges ``keep`` (batch, E + F) in the order of
    ``edge_index(adjacency)``'s kept edge list, nodes pruned by the MLP's rule."""
    edges = edge_index(adjacency)
    n = h.shape[1]
    alive = prune_nodes(keep, edges.mixing_node, edges.mixing_neighbour, n)
    per_relation = keep.new_zeros(keep.shape[0], relations).index_add(
        1, edges.mixing_relation, keep
    )
    loss = (per_relation + 1e-12).sqrt().sum(-1).mean()  # Σ_r ‖A'_r‖_F of a 0/1 mask
    kept = KeptEdges(
        edges.mixing_node,
        edges.mixing_neighbour,
        edges.mixing_relation,
        keep,
        n,
        relations,
        edges.mixing,
    )
    return AbstractedGraph(h, None, alive, loss, kept)


def matched_random_mask(
    graph: AbstractedGraph, adjacency: Tensor, generator: Noise
) -> AbstractedGraph:
    """A random mask per view with the kept-edge count of every relation and the kept-node
    count of the MLP's ``graph`` (module docstring: nodes first, then edges).

    The counts match exactly unless a view's drawn nodes have fewer edges of a relation
    than the MLP kept (then all of them are kept) or a drawn node gets no edge (then it
    is removed); both are rare at the MLP's rates and the measured rates show them.
    """
    if graph.edges is None:
        raise ValueError("matched_random_mask needs the MLP abstractor's kept edges")
    edges = edge_index(adjacency)
    weight = graph.edges.weight.detach()
    batch, n, relations = weight.shape[0], graph.nodes.shape[1], graph.edges.num_relations
    count = weight.new_zeros(batch, relations).index_add(1, edges.mixing_relation, weight)
    others = graph.node_mask.detach().sum(1) - 1.0  # kept nodes besides the agent
    noise = uniform((batch, n), generator)
    noise[:, n // 2] = 2.0  # the agent ranks last among the others
    rank = noise.argsort(1).argsort(1)
    drawn = rank < others.round().long()[:, None]
    drawn[:, n // 2] = True
    candidate = drawn.index_select(1, edges.mixing_node) & drawn.index_select(
        1, edges.mixing_neighbour
    )
    keep = draw_exactly(candidate, edges.mixing_relation, count.round().long(), generator)
    return random_graph(graph.nodes, adjacency, keep.to(weight.dtype), relations)


class RandomAbstractor(nn.Module):
    """Random masks at fixed rates (module docstring): every node but the agent's kept
    with probability ``node_keep``, then every edge between kept nodes with the
    probability that makes ``edge_keep`` of a view's edges kept on average (``edge_keep
    / node_keep²`` between two other nodes, ``edge_keep / node_keep`` at the agent's).
    No scorer, no abstraction loss (0). It draws in training and evaluation alike, from
    the ``generator`` its forward takes.

    Args:
        channels: size of the node states it passes on.
        num_relations: R.
        edge_keep: expected fraction of a view's edges kept.
        node_keep: probability that a node other than the agent's is drawn; a drawn
            node without a kept edge is removed (rare: ``edge_keep / node_keep`` of its
            edges, about 16 at the defaults, are expected kept).
    """

    def __init__(
        self,
        channels: int,
        num_relations: int,
        edge_keep: float = MLP_EDGE_KEEP,
        node_keep: float = MLP_NODE_KEEP,
    ):
        super().__init__()
        check_rates(edge_keep, node_keep)
        self.out_channels = channels
        self.num_relations = num_relations
        self.edge_keep = edge_keep
        self.node_keep = node_keep

    def forward(
        self,
        h: Tensor,
        adjacency: Tensor,
        features: Tensor,
        generator: Noise = None,
    ) -> AbstractedGraph:
        edges = edge_index(adjacency)
        batch, n = h.shape[0], h.shape[1]
        drawn = uniform((batch, n), generator) < self.node_keep
        drawn[:, n // 2] = True
        i, j = edges.mixing_node, edges.mixing_neighbour
        at_agent = (i == n // 2) | (j == n // 2)
        p = torch.where(
            at_agent,
            torch.tensor(self.edge_keep / self.node_keep),
            torch.tensor(self.edge_keep / self.node_keep**2),
        )
        candidate = drawn.index_select(1, i) & drawn.index_select(1, j)
        keep = candidate & (uniform((batch, len(i)), generator) < p)
        graph = random_graph(h, adjacency, keep.to(h.dtype), self.num_relations)
        return AbstractedGraph(h, None, graph.node_mask, h.new_zeros(()), graph.edges)

    def extra_repr(self) -> str:
        return (
            f"channels={self.out_channels}, num_relations={self.num_relations}, "
            f"edge_keep={self.edge_keep}, node_keep={self.node_keep}"
        )


def check_rates(edge_keep: float, node_keep: float) -> None:
    """Raise unless 0 < node_keep ≤ 1 and 0 < edge_keep ≤ node_keep² (the probability of
    an edge between two drawn nodes, ``edge_keep / node_keep²``, is at most 1)."""
    if not 0.0 < node_keep <= 1.0:
        raise ValueError(f"random_node_keep={node_keep!r} is invalid: expected 0 < p ≤ 1")
    if not 0.0 < edge_keep <= node_keep**2:
        raise ValueError(
            f"random_keep={edge_keep!r} is invalid: expected 0 < p ≤ random_node_keep² = "
            f"{node_keep**2:g} (an edge needs both its ends kept)"
        )


class MaskControl(nn.Module):
    """The evaluation-time mask of a graph encoder (``MASK_MODES``): the abstractor's own
    (``sampled``, the default: the graph passes unchanged), the whole view graph
    (``all``) or ``matched_random_mask`` of the abstractor's (``random``, drawn from
    ``generator``). Only an encoder with an MLP abstractor (``applicable``) takes the
    other modes. No parameters: a policy's weights do not change with it."""

    def __init__(self, applicable: bool, relations: Sequence[str] = ()):
        super().__init__()
        self.applicable = applicable
        self.relations = tuple(relations)
        self.mode = "sampled"
        self.generator: Noise = None

    def forward(self, graph: AbstractedGraph, adjacency: Tensor) -> AbstractedGraph:
        if self.mode == "sampled":
            return graph
        if self.mode == "all":
            h = graph.nodes
            return AbstractedGraph(h, adjacency, h.new_ones(h.shape[:-1]), h.new_zeros(()))
        return matched_random_mask(graph, adjacency, self.generator)


def mask_controls(policies: nn.Module | Sequence[nn.Module]) -> list[MaskControl]:
    """The distinct ``MaskControl`` modules of ``policies``."""
    modules = [policies] if isinstance(policies, nn.Module) else list(policies)
    found = {id(m): m for p in modules for m in p.modules() if isinstance(m, MaskControl)}
    return list(found.values())


def check_mask_mode(mode: str) -> None:
    if mode not in MASK_MODES:
        raise ValueError(f"mask={mode!r} is invalid: expected one of {MASK_MODES}")


def set_mask_mode(
    policies: nn.Module | Sequence[nn.Module],
    mode: str,
    generator: Noise = None,
) -> None:
    """Give every graph encoder of ``policies`` the evaluation-time mask ``mode``; a
    ``random`` mask draws from ``generator`` (torch's global generator when None)."""
    check_mask_mode(mode)
    controls = mask_controls(policies)
    if mode != "sampled" and not (controls and all(c.applicable for c in controls)):
        raise ValueError(
            f"mask={mode!r} needs a policy with an MLP abstractor (abstractor='mlp'); "
            "this policy has none"
        )
    for control in controls:
        control.mode = mode
        control.generator = generator


class KeepRates:
    """What the masks of the policies it watches keep, over every view they see: the
    fraction of the view graph's edges kept (overall and per relation) and of its nodes.
    ``watching(policies)`` hooks every ``MaskControl`` of ``policies`` (the mask the
    readout uses, whatever its mode); ``summary`` is None when no graph encoder ran."""

    def __init__(self) -> None:
        self.relations: list[str] = []
        self.kept: Tensor | None = None
        self.total: Tensor | None = None
        self.nodes_kept = 0.0
        self.nodes_total = 0
        self.views = 0

    @contextmanager
    def watching(self, policies: nn.Module | Sequence[nn.Module]) -> Iterator[KeepRates]:
        hooks = [c.register_forward_hook(self._hook) for c in mask_controls(policies)]
        try:
            yield self
        finally:
            for hook in hooks:
                hook.remove()

    def _hook(self, module: nn.Module, args: tuple[Any, ...], graph: AbstractedGraph) -> None:
        adjacency = args[1]
        batch = graph.node_mask.shape[0]
        full = adjacency.sum((-1, -2)).double() * batch
        if self.kept is None or self.total is None:
            self.relations = list(module.relations)  # type: ignore[arg-type]
            self.kept, self.total = torch.zeros_like(full), torch.zeros_like(full)
        self.total += full
        if graph.edges is None:
            self.kept += full
        else:
            weight = graph.edges.weight.detach().double().sum(0)
            self.kept += torch.zeros_like(full).index_add(0, graph.edges.relation, weight)
        self.nodes_kept += float(graph.node_mask.detach().sum())
        self.nodes_total += graph.node_mask.numel()
        self.views += batch

    def summary(self) -> dict[str, Any] | None:
        """``edges_kept``, ``edges_kept_by_relation``, ``nodes_kept`` and ``views``."""
        if self.kept is None or self.total is None:
            return None
        by_relation = (self.kept / self.total).tolist()
        return {
            "edges_kept": float(self.kept.sum() / self.total.sum()),
            "edges_kept_by_relation": dict(zip(self.relations, by_relation, strict=True)),
            "nodes_kept": self.nodes_kept / self.nodes_total,
            "views": self.views,
        }
