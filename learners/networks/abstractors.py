"""Graph abstractors: what of the relational view graph the policy gets to see.

Stages of one agent's perception (``learners.networks.policy.GraphEncoder`` runs them)::

    tiles ─► node features X (N, 7) + Table I adjacency A (R, N, N)      [mjnav.world.graph]
          ─► R-GCN encoder, 8 layers  ─► node states H (N, d)            [learners.networks.rgcn]
          ─► abstractor(H, A, X)      ─► nodes Z, kept adjacency A', node mask, loss
          ─► R-GCN on (Z, A'), ``post_layers`` (default 1)
          ─► readout: every node of Z' in view order, removed nodes zeroed
              (``readout = "pool"``: [Z'_self ‖ mean over the kept nodes]) ─► policy

The abstractor sits after the encoder because the paper scores edges "based on the
aggregated graph processed through the R-GCN": by then every node state already holds
its neighbourhood, so dropping nodes loses little (Sec. III-A). The R-GCN after it is
what makes the kept adjacency matter to the policy: message passing runs on A' only,
so the policy loss reaches the keep/drop scores through the degree-normalised
aggregation as well as the abstraction loss does.

Abstractors (``make_abstractor``):

- ``none``: Z = H, A' = A, every node in the readout, no loss.
- ``mlp``: an MLP scores each edge (r, i, j) of A from [h_i, h_j, h_self] (one output
  unit per relation r); a hard straight-through Gumbel-softmax over (keep, drop) samples
  the mask; edges touching the agent's own node (the centre, index N // 2) are always
  kept, but a node whose scored edges are all dropped is removed with all its edges,
  from message passing and from the readout. Loss: Σ_r ‖A'_r‖_F (the paper's Sec. IV-A),
  averaged over the batch.
- ``random``: random masks at fixed edge and node keep rates, no scorer and no loss
  (``learners.networks.random_masks.RandomAbstractor``, a control for ``mlp``).
- ``rgae``: a relational graph autoencoder: a 2-layer R-GCN encodes H to small latents
  Z; a decoder scores every relation's adjacency bilinearly, ``z_iᵀ D_r z_j``, and
  predicts each node's tile class from z_i. The adjacency target is the relational graph
  of the view's objects (non-floor tiles), which changes with the observation. Loss:
  mean BCE of that adjacency plus cross entropy of the classes. The policy reads Z on
  the unchanged graph.

Randomness: ``mlp`` and ``random`` sample, from the ``generator`` their forward takes
(torch's seeded global RNG when None). Its keep decisions are part of the policy's randomness,
like the sampled moves: they are sampled in training and, by default, in eval mode too,
so an evaluation with sampled moves measures the policy that was trained. Greedy
evaluation (``learners.networks.policy.set_greedy``, with the most likely moves) keeps the edges
whose keep score is positive, without noise. Thresholding under sampled moves costs the
paper pipeline's policy SPL (results/learning_probes.md, probe 56): it sees graphs at
evaluation that it never saw in training.

Two variants and an evaluation control test what the MLP's mask does
(``learners.networks.policy.GraphEncoder``): ``abstractor = "random"``; ``abstract_first``,
the MLP scoring the input features so that removed nodes never reach the encoder; and
the evaluation-time masks of ``learners.networks.random_masks.MASK_MODES`` (the full graph,
or a random mask of the MLP's size, view by view).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import torch
import torch.nn.functional as F
from torch import Tensor, nn

from learners.networks import edge_kernels
from learners.networks.gumbel import binary_gumbel_st, logistic_relaxation
from learners.networks.noise import Noise
from learners.networks.rgcn import RGCN


@dataclass(frozen=True)
class KeptEdges:
    """A per-graph weighted edge list over one view adjacency's edges (all of them)."""

    node: Tensor
    """int64 (E,) the aggregating node i of each edge (``A[r, i, j]``)."""
    neighbour: Tensor
    """int64 (E,) the node j it aggregates from."""
    relation: Tensor
    """int64 (E,) the relation r."""
    weight: Tensor
    """(batch, E) the kept mask (0/1 forward, straight-through gradients)."""
    num_nodes: int
    num_relations: int
    mixing: edge_kernels.MixingEdges | None = None
    """The same structure for the fused kernel of the R-GCN layer that reads the edges
    (``learners.networks.edge_kernels.edge_aggregate``); None: that layer uses torch ops."""

    def dense(self) -> Tensor:
        """The same graph as dense adjacency (batch, R, N, N)."""
        n, r = self.num_nodes, self.num_relations
        flat = (self.node * n + self.neighbour) * r + self.relation
        dense = self.weight.new_zeros(self.weight.shape[0], n * n * r)
        dense = dense.index_copy(1, flat, self.weight)
        return dense.view(-1, n, n, r).movedim(-1, 1)


@dataclass(frozen=True)
class AbstractedGraph:
    """What an abstractor hands on: nodes, kept graph, readout mask and its loss."""

    nodes: Tensor
    """(batch, N, d_out) node states the later stages read."""
    adjacency: Tensor | None
    """The shared (R, N, N) input adjacency when nothing was dropped, else None (the
    kept graph is ``edges``)."""
    node_mask: Tensor
    """(batch, N) 1.0 for nodes in the readout, 0.0 for nodes that dropped out."""
    loss: Tensor
    """Scalar abstraction loss, unweighted (the policy loss adds it with a coefficient)."""
    edges: KeptEdges | None = None
    """Per-graph kept edges (the MLP abstractor's output), or None."""

    def dense_adjacency(self) -> Tensor:
        """The kept graph as (batch, R, N, N), or the shared (R, N, N) input."""
        if self.edges is not None:
            return self.edges.dense()
        assert self.adjacency is not None
        return self.adjacency


class NoAbstractor(nn.Module):
    """The graph as built."""

    def __init__(self, channels: int):
        super().__init__()
        self.out_channels = channels

    def forward(
        self,
        h: Tensor,
        adjacency: Tensor,
        features: Tensor,
        generator: Noise = None,
    ) -> AbstractedGraph:
        mask = h.new_ones(h.shape[:-1])
        return AbstractedGraph(h, adjacency, mask, h.new_zeros(()))


def frobenius_loss(adjacency: Tensor) -> Tensor:
    """Σ_r ‖A_r‖_F of (batch, R, N, N) adjacency, averaged over the batch."""
    # ε inside the root: an all-dropped relation would otherwise give a NaN gradient.
    return (adjacency.square().sum(dim=(-2, -1)) + 1e-12).sqrt().sum(-1).mean()


def self_edges(num_relations: int, num_nodes: int, device: torch.device) -> Tensor:
    """bool (R, N, N): the entries (r, i, j) with i or j the agent's own node N // 2."""
    touches = torch.zeros(num_nodes, num_nodes, dtype=torch.bool, device=device)
    touches[num_nodes // 2, :] = True
    touches[:, num_nodes // 2] = True
    return touches.expand(num_relations, -1, -1)


@dataclass(frozen=True)
class EdgeIndex:
    """Flat indices of a view adjacency's edges into its relation-last (N, N, R) layout."""

    scored: Tensor
    """int64 (E,) edges the MLP decides on (neither end is the agent's node)."""
    source: Tensor
    """int64 (E,) node i of each scored edge (the aggregating node)."""
    target: Tensor
    """int64 (E,) node j of each scored edge."""
    scored_relation: Tensor
    """int64 (E,) relation of each scored edge."""
    forced_other: Tensor
    """int64 (F,) the end of each forced edge that is not the agent."""
    forced_relation: Tensor
    """int64 (F,) relation of each forced edge."""
    forced_source: Tensor
    """int64 (F,) node i of each forced edge."""
    forced_target: Tensor
    """int64 (F,) node j of each forced edge."""
    pair_source: Tensor
    """int64 (P,) node i of each distinct (i, j) pair among the scored edges."""
    pair_target: Tensor
    """int64 (P,) node j of each pair."""
    scored_score: Tensor
    """int64 (E,) index of each scored edge in the flat (P, R) per-pair scores."""
    scored_degree: Tensor
    """float (N,) scored edges at each node, either end (at least 1)."""
    pairs: edge_kernels.PairEdges
    """The scored edges grouped by pair, for the fused scoring kernel."""
    abstraction: edge_kernels.AbstractionEdges
    """The edges as the fused node-removal kernel reads them."""
    mixing_node: Tensor
    """int64 (E + F,) node i of the kept edge list (scored edges, then forced ones)."""
    mixing_neighbour: Tensor
    """int64 (E + F,) node j of the kept edge list."""
    mixing_relation: Tensor
    """int64 (E + F,) relation of the kept edge list."""
    mixing: edge_kernels.MixingEdges
    """The kept edge list's structure for the fused R-GCN mixing."""


_EDGE_CACHE: dict[tuple[int, tuple[int, ...], int], tuple[Tensor, EdgeIndex]] = {}


def edge_index(adjacency: Tensor) -> EdgeIndex:
    """The ``EdgeIndex`` of an (R, N, N) adjacency, computed once per adjacency tensor."""
    key = (adjacency.data_ptr(), tuple(adjacency.shape), adjacency._version)
    hit = _EDGE_CACHE.get(key)
    if hit is not None and hit[0] is adjacency:
        return hit[1]
    r, i, j = adjacency.nonzero(as_tuple=True)
    n, relations = adjacency.shape[-1], adjacency.shape[0]
    flat = (i * n + j) * relations + r
    touches = (i == n // 2) | (j == n // 2)
    other = torch.where(i == n // 2, j, i)
    si, sj = i[~touches], j[~touches]
    sr, fr = r[~touches], r[touches]
    pairs, scored_pair = torch.unique(si * n + sj, return_inverse=True)
    degree = torch.bincount(torch.cat([si, sj]), minlength=n).clamp_min(1).float()
    node, neighbour = torch.cat([si, i[touches]]), torch.cat([sj, j[touches]])
    relation = torch.cat([sr, fr])
    as_numpy = lambda t: t.cpu().numpy().astype(np.int64)  # noqa: E731
    edges = EdgeIndex(
        flat[~touches],
        si,
        sj,
        sr,
        other[touches],
        fr,
        i[touches],
        j[touches],
        pairs // n,
        pairs % n,
        scored_pair * relations + sr,
        degree,
        edge_kernels.PairEdges.build(pairs // n, pairs % n, sr, scored_pair),
        edge_kernels.AbstractionEdges(
            as_numpy(si),
            as_numpy(sj),
            as_numpy(sr),
            as_numpy(other[touches]),
            as_numpy(fr),
            degree.double().cpu().numpy(),
            n,
            relations,
        ),
        node,
        neighbour,
        relation,
        edge_kernels.MixingEdges.build(
            as_numpy(node), as_numpy(neighbour), as_numpy(relation), n, relations
        ),
    )
    if len(_EDGE_CACHE) > 64:
        _EDGE_CACHE.clear()
    _EDGE_CACHE[key] = (adjacency, edges)
    return edges


KEEP_BIAS = 2.0
"""Initial keep score of every edge of the MLP abstractor."""


class MLPAbstractor(nn.Module):
    """Keeps or drops every relational edge by a learnt score (see the module docstring).

    The scoring MLP reads [h_i, h_j, h_self] through one hidden layer shared by all
    relations, and its output layer has one unit per relation (the relation's one-hot
    entering at the last layer): the hidden layer is computed once per node pair that
    has a scored edge (2,256 pairs in an ``all14`` 7×7 view), its output gives all R
    scores of the pair, and the ~5,000 scored edges pick theirs. Nothing of size
    (batch, N, N, R) is formed: the kept graph goes on as a weighted edge list
    (``KeptEdges``) that the next R-GCN layer aggregates over directly
    (``learners.networks.rgcn.RGCNLayer.propagate_edges``). The dense form (scores for every
    (i, j, r), a dense masked adjacency) cost 17 ms of a 38 ms policy step at batch 32.

    Node removal: the edges touching the agent's own node are always kept (the paper:
    "so that the agent can determine his next step"), but they do not keep a node alive
    on their own, or with ``all14``/``remote4`` (where the agent relates to every tile) no
    node could ever be removed. A node stays when one of its scored edges survives; the
    others lose every edge, the agent's included, and leave message passing and the
    readout (``node_mask``).

    Args:
        channels: size of the R-GCN node states it scores from (and passes on).
        num_relations: R; the output layer has one unit per relation.
        hidden: width of the scoring MLP's hidden layer (8; on the torch path its
            (batch, pairs, hidden) activations are the abstractor's largest tensor, and
            16 cost 1.3× the step; the fused kernel never stores them).
        tau: Gumbel-softmax temperature of the backward relaxation.
        fused: run the scoring, the node removal and the next layer's mixing in the
            fused kernels of ``learners.networks.edge_kernels`` where they can run (CPU tensors,
            numba installed): the same values and gradients as the torch expressions
            here, a training step of the paper's policy 2× faster. False: torch only.
    """

    def __init__(
        self,
        channels: int,
        num_relations: int,
        hidden: int = 8,
        tau: float = 1.0,
        fused: bool = True,
    ):
        super().__init__()
        self.fused = fused
        self.greedy = False  # eval mode: threshold the keep scores (policy.set_greedy)
        if not tau > 0:
            raise ValueError(f"tau={tau!r} is invalid: expected a positive temperature")
        self.out_channels = channels
        self.num_relations = num_relations
        self.tau = tau
        # First layer of the MLP on [h_i, h_j, h_self], split by input so it is computed
        # per node, then broadcast over the node pairs.
        self.target = nn.Linear(channels, hidden)
        self.source = nn.Linear(channels, hidden, bias=False)
        self.own = nn.Linear(channels, hidden, bias=False)
        self.out = nn.Linear(hidden, num_relations)
        # Start by keeping most edges (P(keep) = sigmoid(2) ≈ 0.88): with scores near 0
        # every view lost half its edges at random, and the Frobenius penalty, the only
        # consistent gradient early in training, then emptied the graph
        # (results/learning_probes.md, probes 25-26).
        nn.init.constant_(self.out.bias, KEEP_BIAS)

    @property
    def sampling(self) -> bool:
        """Whether the keep decisions are sampled: in training, and in eval unless greedy."""
        return self.training or not self.greedy

    def edge_scores(self, h: Tensor, edges: EdgeIndex) -> Tensor:
        """Keep logits (batch, E) of the scored edges of ``edges``, in their order."""
        own = self.own(h[:, h.shape[1] // 2])[:, None]  # (batch, 1, hidden)
        target, source = self.target(h) + own, self.source(h)
        if self.fused and edge_kernels.fused_available(target, source):
            return edge_kernels.edge_scores(
                target, source, self.out.weight, self.out.bias, edges.pairs
            )
        # index_select, not x[:, index]: its backward is an index_add, not a sorting
        # index_put (which was 20% of a training step).
        pre = target.index_select(1, edges.pair_source) + source.index_select(1, edges.pair_target)
        per_pair = self.out(torch.relu(pre))  # (batch, P, R)
        scores = per_pair.flatten(1).index_select(1, edges.scored_score)
        # edge-major in memory, as the fused kernel's: the Gumbel noise is drawn in memory
        # order, so both paths draw the same noise for the same edge
        return scores.t().contiguous().t()

    def keep_mask(self, scores: Tensor, generator: Noise) -> Tensor:
        """Hard 0/1 keep decisions with straight-through gradients, shaped like ``scores``."""
        if not self.sampling:
            return (scores > 0).to(scores.dtype)
        return binary_gumbel_st(scores, self.tau, generator)  # Gumbel-softmax on (keep, drop)

    def forward(
        self,
        h: Tensor,
        adjacency: Tensor,
        features: Tensor,
        generator: Noise = None,
    ) -> AbstractedGraph:
        batch, n = h.shape[0], h.shape[1]
        if adjacency.dim() != 3 or adjacency.shape[0] != self.num_relations:
            raise ValueError(
                f"expected one view adjacency ({self.num_relations}, N, N) shared by the batch, "
                f"got {tuple(adjacency.shape)}"
            )
        edges = edge_index(adjacency)
        # Only the scored edges (not touching the agent) are sampled: ~16% of (R, N, N).
        scores = self.edge_scores(h, edges)  # (batch, E)
        # A node lives while one of its scored edges is kept (hard 0/1 forward); its
        # gradient is straight-through the mean keep of its scored edges, so the
        # policy's gradient on a node's presence (through the readout and the
        # messages) reaches its edges' scores.
        if self.fused and edge_kernels.fused_available(scores):
            with torch.no_grad():  # the draw of binary_gumbel_st: the same decisions
                soft = (
                    logistic_relaxation(scores, self.tau, generator)
                    if self.sampling
                    else (scores > 0).to(scores.dtype)
                )
            weight, node_mask, loss = edge_kernels.abstract_edges(
                scores, soft, self.tau, edges.abstraction
            )
            kept = KeptEdges(
                edges.mixing_node,
                edges.mixing_neighbour,
                edges.mixing_relation,
                weight,
                n,
                self.num_relations,
                edges.mixing,
            )
            return AbstractedGraph(h, None, node_mask, loss, kept)
        keep = self.keep_mask(scores, generator)
        ends = torch.cat([edges.source, edges.target])
        kept_ends = h.new_zeros(batch, n).index_add(1, ends, torch.cat([keep, keep], 1))
        mean_keep = kept_ends / edges.scored_degree
        alive = (kept_ends.detach() > 0).to(h.dtype)
        alive[:, n // 2] = 1.0  # the agent's own node is never removed
        node_mask = alive + (mean_keep - mean_keep.detach())  # exactly 0/1 forward
        ends = node_mask.index_select(1, edges.source) * node_mask.index_select(1, edges.target)
        keep = keep * ends
        # an agent edge lives while its other end does
        forced = node_mask.index_select(1, edges.forced_other)
        # Σ_r ‖A'_r‖_F from the edges alone.
        squares = h.new_zeros(batch, self.num_relations)
        squares.index_add_(1, edges.scored_relation, keep.square())
        squares.index_add_(1, edges.forced_relation, forced.square())
        loss = (squares + 1e-12).sqrt().sum(-1).mean()
        kept = KeptEdges(
            edges.mixing_node,
            edges.mixing_neighbour,
            edges.mixing_relation,
            torch.cat([keep, forced], dim=1),
            n,
            self.num_relations,
        )
        return AbstractedGraph(h, None, node_mask, loss, kept)

    def extra_repr(self) -> str:
        return (
            f"channels={self.out_channels}, num_relations={self.num_relations}, "
            f"tau={self.tau}, fused={self.fused}"
        )


class _ObjectBCESum(torch.autograd.Function):
    """Σ over i ≠ j of ``softplus(x) − t·x`` for node-major logits x (batch, N, R, N)
    ``[b, i, r, j]`` and a sparse target t: ``weight`` (batch, E) at the flat positions
    ``index`` (E,) of every graph's (N·R·N) logits (i ≠ j). The backward is one sigmoid
    written in place of the dense gradient, minus the target at its E positions."""

    @staticmethod
    def forward(
        ctx: torch.autograd.function.FunctionCtx, logits: Tensor, index: Tensor, weight: Tensor
    ) -> Tensor:
        ctx.save_for_backward(logits, index, weight)
        batch = logits.shape[0]
        diagonal = logits.diagonal(dim1=1, dim2=3)  # (batch, R, N): the i = j pairs
        picked = logits.reshape(batch, -1).index_select(1, index)
        return F.softplus(logits).sum() - F.softplus(diagonal).sum() - (picked * weight).sum()

    @staticmethod
    def backward(
        ctx: torch.autograd.function.FunctionCtx, grad: Tensor
    ) -> tuple[Tensor, None, None]:
        logits, index, weight = ctx.saved_tensors  # type: ignore[attr-defined]
        out = torch.sigmoid(logits).mul_(grad)
        out.diagonal(dim1=1, dim2=3).zero_()
        out.view(logits.shape[0], -1).index_add_(1, index, weight * -grad)
        return out, None, None


def object_bce(z: Tensor, decoder: Tensor, adjacency: Tensor, objects: Tensor) -> Tensor:
    """Mean BCE with logits ``z_iᵀ D_r z_j`` of the objects' graph, over the pairs i ≠ j.

    The target is ``A[r, i, j] · o_i · o_j`` (``RGAEAbstractor.object_adjacency``) for z
    (batch, N, L), D (R, L, L), adjacency (R, N, N) shared or (batch, R, N, N), and the
    objects o (batch, N) (1 for a non-floor tile; no gradient flows to the target). The
    per-pair loss is ``softplus(x) − t·x``: one softplus sum over the logits, and a
    target term that reads only the adjacency's edges, in a custom autograd function
    whose backward is one sigmoid. The logits are laid out node-major (batch, N·R, N):
    one batched matmul by z, no broadcast copy. Values and gradients are those of
    ``binary_cross_entropy_with_logits`` on the dense form (tests/learners/networks);
    the dense form was about 40% of an RGAE rollout.
    """
    batch, n, latent = z.shape
    relations = decoder.shape[0]
    if tuple(adjacency.shape) not in ((relations, n, n), (batch, relations, n, n)):
        raise ValueError(
            f"expected adjacency ({relations}, {n}, {n}) or ({batch}, {relations}, {n}, {n}) "
            f"for latents {tuple(z.shape)}, got {tuple(adjacency.shape)}"
        )
    if objects.shape != (batch, n):
        raise ValueError(f"expected objects ({batch}, {n}), got {tuple(objects.shape)}")
    projected = z.reshape(batch * n, latent) @ decoder.transpose(0, 1).reshape(latent, -1)
    logits = projected.view(batch, n * relations, latent) @ z.transpose(1, 2)
    with torch.no_grad():  # the target: no gradient reaches the objects
        if adjacency.dim() == 3:  # one graph for the batch
            r, i, j = adjacency.nonzero(as_tuple=True)
            off = i != j
            r, i, j = r[off], i[off], j[off]
            index = (i * relations + r) * n + j
            weight = adjacency[r, i, j] * objects.index_select(1, i) * objects.index_select(1, j)
        else:  # per graph: every graph's edges, padded with zero weights to one length
            dense = adjacency.movedim(1, 2).reshape(batch, -1)  # [b, (i·R + r)·N + j]
            i = torch.arange(n, device=z.device)
            pairs = objects.unsqueeze(-1) * objects.unsqueeze(-2) * (i[:, None] != i)
            dense = dense.view(batch, n, relations, n) * pairs.unsqueeze(2)
            index = (dense != 0).any(0).flatten().nonzero().squeeze(1)
            weight = dense.reshape(batch, -1).index_select(1, index)
    total = _ObjectBCESum.apply(logits.view(batch, n, relations, n), index, weight)
    return total / (batch * relations * n * (n - 1))


class RGAEAbstractor(nn.Module):
    """Relational graph autoencoder (see the module docstring).

    Args:
        channels: size of the R-GCN node states it encodes.
        num_relations: R, one bilinear decoder matrix each.
        latent: size of the node latents the policy reads (the policy passes half of the
            R-GCN width: a compressed code, read by the same readout as the others).
        num_classes: tile classes, the first ``num_classes`` node features (one-hot).
        num_bases: bases of the encoder's R-GCN layers.
    """

    def __init__(
        self,
        channels: int,
        num_relations: int,
        latent: int = 8,
        num_classes: int = 5,
        num_bases: int = 4,
    ):
        super().__init__()
        self.out_channels = latent
        self.num_classes = num_classes
        self.encoder = RGCN(
            channels,
            channels,
            num_relations,
            num_layers=2,
            num_bases=num_bases,
            out_channels=latent,
            final_activation=False,
        )
        self.relation_decoder = nn.Parameter(torch.empty(num_relations, latent, latent))
        self.class_decoder = nn.Linear(latent, num_classes)
        nn.init.xavier_uniform_(self.relation_decoder)

    def decode(self, z: Tensor) -> tuple[Tensor, Tensor]:
        """Adjacency logits (batch, R, N, N) = z_iᵀ D_r z_j and class logits (batch, N, C)."""
        adjacency = (z.unsqueeze(1) @ self.relation_decoder) @ z.unsqueeze(1).transpose(-1, -2)
        return adjacency, self.class_decoder(z)

    def object_adjacency(self, adjacency: Tensor, features: Tensor) -> Tensor:
        """The target graph: relations between the objects of the view (batch, R, N, N).

        ``A_r[i, j]`` kept where both tiles are objects (not floor). The view's full
        adjacency is the same for every observation, so reconstructing it carries no
        information; the objects' relational graph changes with what the agent sees.
        """
        objects = 1.0 - features[..., 0]  # one-hot class 0 is FLOOR
        pairs = objects.unsqueeze(-1) * objects.unsqueeze(-2)  # (batch, N, N)
        return adjacency * pairs.unsqueeze(1)

    def reconstruction_loss(self, z: Tensor, adjacency: Tensor, features: Tensor) -> Tensor:
        """BCE of the objects' relational graph (off-diagonal) plus CE of the node classes.

        The BCE is ``object_bce``'s: the value of ``binary_cross_entropy_with_logits`` on
        ``decode``'s logits and ``object_adjacency``'s target, averaged over the
        off-diagonal pairs, without forming the dense target (it was about 40% of an RGAE
        training step).
        """
        bce = object_bce(z, self.relation_decoder, adjacency, 1.0 - features[..., 0])
        classes = features[..., : self.num_classes].argmax(-1)
        ce = F.cross_entropy(self.class_decoder(z).flatten(0, 1), classes.flatten())
        return bce + ce

    def forward(
        self,
        h: Tensor,
        adjacency: Tensor,
        features: Tensor,
        generator: Noise = None,
    ) -> AbstractedGraph:
        z = self.encoder(h, adjacency)
        # The reconstruction (a (batch, R, N, N) decoding) is only a training loss: acting
        # without gradients (evaluation, a rollout's bootstrap values) skips it, which made
        # the RGAE policy's evaluation ~N× faster; its loss then reads NaN, never 0.
        if torch.is_grad_enabled():
            loss = self.reconstruction_loss(z, adjacency, features)
        else:
            loss = z.new_full((), math.nan)
        return AbstractedGraph(z, adjacency, z.new_ones(z.shape[:-1]), loss)


ABSTRACTORS = ("none", "mlp", "rgae")


def make_abstractor(
    name: str, channels: int, num_relations: int, num_classes: int = 5, **options: float
) -> NoAbstractor | MLPAbstractor | RGAEAbstractor:
    """The abstractor called ``name`` (one of ``ABSTRACTORS``); ``options`` go to its class.
    (``random`` is ``learners.networks.random_masks.RandomAbstractor``, built on this
    module's graph types.)"""
    if name == "none":
        if options:
            raise ValueError(f"abstractor 'none' takes no options, got {sorted(options)}")
        return NoAbstractor(channels)
    if name == "mlp":
        return MLPAbstractor(channels, num_relations, **options)  # type: ignore[arg-type]
    if name == "rgae":
        return RGAEAbstractor(channels, num_relations, num_classes=num_classes, **options)  # type: ignore[arg-type]
    raise ValueError(f"unknown abstractor {name!r}; expected one of {ABSTRACTORS}")
