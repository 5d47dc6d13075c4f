"""Fused CPU kernels for the MLP abstractor's per-edge work (numba), with their gradients.

The MLP abstractor (``learners.networks.abstractors.MLPAbstractor``) and the R-GCN layer after
it work on ~5,300 edges of every view graph. Written as torch expressions, each step is
a pass over a (batch, edges) or (batch, node pairs, hidden) tensor, and a training
step of the paper's policy spent most of its time in those passes: at batch 64 on one
core, the edge scoring took 24 ms forward and backward, the node removal and kept
graph with the post R-GCN layer another ~25 ms, against 14 ms for the whole 8-layer
encoder. The kernels here do the same arithmetic in one loop nest each, the batch the
innermost loop (so each loop is a vector operation over the batch), and never store
the per-pair hidden layer:

- ``edge_scores``: the scoring MLP's hidden layer relu(t_i + s_j) per node pair and the
  per-relation output units of that pair's edges (``MLPAbstractor.edge_scores``);
  0.4 ms forward and 1.2 ms backward at batch 64 (the torch path: 12 ms and 12 ms);
- ``abstract_edges``: the binary straight-through Gumbel decisions, node removal, the
  kept edge weights and the Frobenius loss (``MLPAbstractor.forward``);
- ``edge_aggregate``: the message sum of the R-GCN layer that reads the kept edges
  (``learners.networks.rgcn.RGCNLayer.propagate_edges``): for every node pair with an
  edge, its relations' degree-normalised weights mixed through the basis coefficients,
  times the neighbour's basis products.

Together with a first version of the last one (the mixed adjacency scattered by a
kernel, then a ``bmm``) they took the paper's MLP + 6-bit policy from 1,500 to 2,650–3,030 agent-steps/s
of training on two cores (``mjnav bench train``). Layouts: node states enter the scoring
feature-major (N, hidden, batch); scores, keep decisions and edge weights are
edge-major (E, batch) in memory and reach torch as (batch, E) views of it.

Each is a ``torch.autograd.Function`` with a hand-written backward; the torch
expressions they replace stay in the modules above as the reference (used where
``fused_available`` is False: numba missing, tensors off the CPU or not float32/64),
and ``tests/learners/networks/test_edge_kernels.py`` checks values and gradients against them.
Loops run in a fixed order on one thread, so results are deterministic.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
import torch
from torch import Tensor

try:
    from numba import njit
except ImportError:  # pragma: no cover - numba is a dependency; the torch path remains
    njit = None


def fused_available(*tensors: Tensor) -> bool:
    """Whether the kernels can run on these tensors (numba present, CPU, float32/64)."""
    if njit is None:
        return False
    dtypes = {t.dtype for t in tensors}
    return (
        len(dtypes) == 1
        and dtypes <= {torch.float32, torch.float64}
        and all(t.device.type == "cpu" for t in tensors)
    )


Array = np.ndarray


def _numpy(t: Tensor) -> np.ndarray:
    return t.detach().contiguous().numpy()


# ---------------------------------------------------------------------------------------
# Edge scoring: score[b, e] = bias[r_e] + W[r_e] · relu(T[b, i_e] + S[b, j_e])


@dataclass(frozen=True)
class PairEdges:
    """The scored edges grouped by node pair (CSR), for ``edge_scores``."""

    pair_source: np.ndarray
    """int64 (P,) node i of each pair."""
    pair_target: np.ndarray
    """int64 (P,) node j of each pair."""
    start: np.ndarray
    """int64 (P + 1,) the pair's edges are ``start[p]:start[p + 1]`` of the two below."""
    relation: np.ndarray
    """int64 (E,) relation of each edge, grouped by pair."""
    column: np.ndarray
    """int64 (E,) the edge's column in the (batch, E) scores."""

    @classmethod
    def build(
        cls, pair_source: Tensor, pair_target: Tensor, edge_relation: Tensor, edge_pair: Tensor
    ) -> PairEdges:
        """From each scored edge's pair index and relation (edge order = score columns)."""
        edge_pair, edge_relation = edge_pair.cpu(), edge_relation.cpu()
        order = torch.argsort(edge_pair, stable=True)
        counts = torch.bincount(edge_pair, minlength=len(pair_source))
        start = torch.zeros(len(pair_source) + 1, dtype=torch.int64)
        start[1:] = torch.cumsum(counts, 0)
        as_numpy = lambda t: t.cpu().numpy().astype(np.int64)  # noqa: E731
        return cls(
            as_numpy(pair_source),
            as_numpy(pair_target),
            as_numpy(start),
            as_numpy(edge_relation[order]),
            as_numpy(order),
        )


def _scores_forward(
    t: Array,
    s: Array,
    w: Array,
    bias: Array,
    pi: Array,
    pj: Array,
    start: Array,
    rel: Array,
    col: Array,
    out: Array,
) -> None:  # pragma: no cover - numba
    # Feature-major t, s (N, hidden, batch) and edge-major out (E, batch): the batch is
    # the innermost loop everywhere, so every loop is a vector operation over the batch
    # (3.5× faster than vectorising over the 8 hidden units).
    hidden, batch = t.shape[1], t.shape[2]
    x = np.empty((hidden, batch), t.dtype)
    for p in range(pi.shape[0]):
        i, j = pi[p], pj[p]
        for k in range(hidden):
            for b in range(batch):
                v = t[i, k, b] + s[j, k, b]
                x[k, b] = v if v > 0 else 0.0
        for q in range(start[p], start[p + 1]):
            r, c = rel[q], col[q]
            for b in range(batch):
                out[c, b] = bias[r]
            for k in range(hidden):
                weight = w[r, k]
                for b in range(batch):
                    out[c, b] += weight * x[k, b]


def _scores_backward(
    t: Array,
    s: Array,
    w: Array,
    pi: Array,
    pj: Array,
    start: Array,
    rel: Array,
    col: Array,
    grad: Array,
    gt: Array,
    gs: Array,
    gw: Array,
    gb: Array,
) -> None:  # pragma: no cover - numba
    # Layouts as the forward; grad (E, batch).
    hidden, batch = t.shape[1], t.shape[2]
    x = np.empty((hidden, batch), t.dtype)
    gx = np.empty((hidden, batch), t.dtype)
    for p in range(pi.shape[0]):
        i, j = pi[p], pj[p]
        for k in range(hidden):
            for b in range(batch):
                v = t[i, k, b] + s[j, k, b]
                x[k, b] = v if v > 0 else 0.0
                gx[k, b] = 0.0
        for q in range(start[p], start[p + 1]):
            r, c = rel[q], col[q]
            acc = 0.0
            for b in range(batch):
                acc += grad[c, b]
            gb[r] += acc
            for k in range(hidden):
                weight = w[r, k]
                acc = 0.0
                for b in range(batch):
                    g = grad[c, b]
                    acc += g * x[k, b]
                    gx[k, b] += g * weight
                gw[r, k] += acc
        for k in range(hidden):
            for b in range(batch):
                d = gx[k, b] if x[k, b] > 0 else 0.0  # branch-free: the sign is a coin flip
                gt[i, k, b] += d
                gs[j, k, b] += d


def _feature_major(x: Tensor) -> Tensor:
    """(batch, N, hidden) → contiguous (N, hidden, batch)."""
    return x.detach().permute(1, 2, 0).contiguous()


class _EdgeScores(torch.autograd.Function):
    @staticmethod
    def forward(
        ctx: Any, t: Tensor, s: Tensor, w: Tensor, bias: Tensor, pairs: PairEdges
    ) -> Tensor:
        t, s = _feature_major(t), _feature_major(s)
        out = t.new_empty(len(pairs.column), t.shape[2])
        _kernels()["scores_forward"](
            t.numpy(),
            s.numpy(),
            _numpy(w),
            _numpy(bias),
            pairs.pair_source,
            pairs.pair_target,
            pairs.start,
            pairs.relation,
            pairs.column,
            out.numpy(),
        )
        ctx.save_for_backward(t, s, w.detach())
        ctx.pairs = pairs
        return out.t()

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> tuple[Tensor | None, ...]:
        t, s, w = ctx.saved_tensors
        pairs: PairEdges = ctx.pairs
        gt, gs, gw = torch.zeros_like(t), torch.zeros_like(s), torch.zeros_like(w)
        gb = w.new_zeros(w.shape[0])
        _kernels()["scores_backward"](
            t.numpy(),
            s.numpy(),
            w.numpy(),
            pairs.pair_source,
            pairs.pair_target,
            pairs.start,
            pairs.relation,
            pairs.column,
            _numpy(grad.t()),
            gt.numpy(),
            gs.numpy(),
            gw.numpy(),
            gb.numpy(),
        )
        return gt.permute(2, 0, 1), gs.permute(2, 0, 1), gw, gb, None


def edge_scores(
    target: Tensor, source: Tensor, weight: Tensor, bias: Tensor, pairs: PairEdges
) -> Tensor:
    """(batch, E) ``bias[r_e] + weight[r_e] · relu(target[:, i_e] + source[:, j_e])``.

    target, source (batch, N, hidden); weight (R, hidden), bias (R,): the output layer.
    """
    return _EdgeScores.apply(target, source, weight, bias, pairs)


# ---------------------------------------------------------------------------------------
# Keep decisions, node removal, kept weights and the Frobenius loss


@dataclass(frozen=True)
class AbstractionEdges:
    """The view graph's edges as ``abstract_edges`` reads them."""

    source: np.ndarray
    """int64 (E,) node i of each scored edge."""
    target: np.ndarray
    """int64 (E,) node j of each scored edge."""
    relation: np.ndarray
    """int64 (E,) relation of each scored edge."""
    forced_other: np.ndarray
    """int64 (F,) the end of each forced (agent) edge that is not the agent."""
    forced_relation: np.ndarray
    """int64 (F,) relation of each forced edge."""
    degree: np.ndarray
    """float64 (N,) scored edges at each node, either end (at least 1)."""
    num_nodes: int
    num_relations: int


def _abstract_forward(
    soft: Array,
    tau: float,
    src: Array,
    tgt: Array,
    rel: Array,
    fother: Array,
    frel: Array,
    centre: int,
    keep: Array,
    weight: Array,
    node_mask: Array,
    dsoft: Array,
    norms: Array,
) -> None:  # pragma: no cover - numba
    # Edge-major: soft, keep, dsoft (E, batch), weight (E + F, batch), node_mask (N,
    # batch), norms (R, batch); the batch loop is innermost and vectorises.
    scored, batch = soft.shape
    forced = fother.shape[0]
    kept_ends = np.zeros(node_mask.shape, soft.dtype)
    squares = np.zeros(norms.shape, np.float64)
    for e in range(scored):
        i, j = src[e], tgt[e]
        for b in range(batch):
            p = soft[e, b]
            hard = 1.0 if p > 0.5 else 0.0
            dsoft[e, b] = p * (1.0 - p) / tau  # d soft / d score
            keep[e, b] = hard
            kept_ends[i, b] += hard
            kept_ends[j, b] += hard
    for n in range(node_mask.shape[0]):
        for b in range(batch):
            node_mask[n, b] = 1.0 if kept_ends[n, b] > 0 else 0.0
    node_mask[centre, :] = 1.0
    for e in range(scored):
        i, j, r = src[e], tgt[e], rel[e]
        for b in range(batch):
            kept = keep[e, b] * node_mask[i, b] * node_mask[j, b]
            weight[e, b] = kept
            squares[r, b] += kept * kept
    for f in range(forced):
        n, r = fother[f], frel[f]
        for b in range(batch):
            kept = node_mask[n, b]
            weight[scored + f, b] = kept
            squares[r, b] += kept * kept
    for r in range(norms.shape[0]):
        for b in range(batch):
            norms[r, b] = math.sqrt(squares[r, b] + 1e-12)


def _abstract_backward(
    g_weight: Array,
    g_mask: Array,
    g_loss: float,
    keep: Array,
    weight: Array,
    node_mask: Array,
    dsoft: Array,
    norms: Array,
    src: Array,
    tgt: Array,
    rel: Array,
    fother: Array,
    frel: Array,
    degree: Array,
    g_scores: Array,
) -> None:  # pragma: no cover - numba
    # Layouts as the forward; g_weight (E + F, batch), g_mask (N, batch), g_scores (E, batch).
    scored, batch = g_scores.shape
    forced = fother.shape[0]
    g_node = np.empty(node_mask.shape, g_scores.dtype)
    scale = g_loss / batch  # the loss is the batch mean of Σ_r ‖A'_r‖_F
    g_node[:] = g_mask
    for f in range(forced):  # forced weight = mask of the other end
        n, r = fother[f], frel[f]
        for b in range(batch):
            g_node[n, b] += g_weight[scored + f, b] + scale * weight[scored + f, b] / norms[r, b]
    for e in range(scored):  # kept = keep · mask_i · mask_j
        i, j, r = src[e], tgt[e], rel[e]
        for b in range(batch):
            g_kept = g_weight[e, b] + scale * weight[e, b] / norms[r, b]
            mi, mj = node_mask[i, b], node_mask[j, b]
            g_scores[e, b] = g_kept * mi * mj  # d/d keep so far
            g_node[i, b] += g_kept * keep[e, b] * mj
            g_node[j, b] += g_kept * keep[e, b] * mi
    for n in range(g_node.shape[0]):  # mask = alive + (mean keep − its detached value)
        inverse = 1.0 / degree[n]
        for b in range(batch):
            g_node[n, b] *= inverse
    for e in range(scored):  # keep = hard + soft − detached soft
        i, j = src[e], tgt[e]
        for b in range(batch):
            g_scores[e, b] = (g_scores[e, b] + g_node[i, b] + g_node[j, b]) * dsoft[e, b]


def _edge_major(x: Tensor) -> np.ndarray:
    """A (batch, E) tensor as a contiguous (E, batch) array (no copy when it is one)."""
    return x.detach().t().contiguous().numpy()


class _AbstractEdges(torch.autograd.Function):
    @staticmethod
    def forward(
        ctx: Any, scores: Tensor, soft: Tensor, tau: float, edges: AbstractionEdges
    ) -> tuple[Tensor, Tensor, Tensor]:
        batch, scored = soft.shape
        new = lambda *shape: soft.new_empty(*shape)  # noqa: E731
        keep, dsoft = new(scored, batch), new(scored, batch)
        weight = new(scored + len(edges.forced_other), batch)
        node_mask, norms = new(edges.num_nodes, batch), new(edges.num_relations, batch)
        _kernels()["abstract_forward"](
            _edge_major(soft),
            float(tau),
            edges.source,
            edges.target,
            edges.relation,
            edges.forced_other,
            edges.forced_relation,
            edges.num_nodes // 2,
            keep.numpy(),
            weight.numpy(),
            node_mask.numpy(),
            dsoft.numpy(),
            norms.numpy(),
        )
        ctx.save_for_backward(keep, weight, node_mask, dsoft, norms)
        ctx.edges = edges
        return weight.t(), node_mask.t(), norms.sum(0).mean()

    @staticmethod
    def backward(
        ctx: Any, g_weight: Tensor | None, g_mask: Tensor | None, g_loss: Tensor | None
    ) -> tuple[Tensor | None, ...]:
        keep, weight, node_mask, dsoft, norms = ctx.saved_tensors
        edges: AbstractionEdges = ctx.edges
        g_weight_em = (
            np.zeros(weight.shape, weight.numpy().dtype)
            if g_weight is None
            else _edge_major(g_weight)
        )
        g_mask_em = (
            np.zeros(node_mask.shape, node_mask.numpy().dtype)
            if g_mask is None
            else _edge_major(g_mask)
        )
        g_scores = torch.empty_like(keep)
        _kernels()["abstract_backward"](
            g_weight_em,
            g_mask_em,
            0.0 if g_loss is None else float(g_loss),
            keep.numpy(),
            weight.numpy(),
            node_mask.numpy(),
            dsoft.numpy(),
            norms.numpy(),
            edges.source,
            edges.target,
            edges.relation,
            edges.forced_other,
            edges.forced_relation,
            edges.degree,
            g_scores.numpy(),
        )
        return g_scores.t(), None, None, None


def abstract_edges(
    scores: Tensor, soft: Tensor, tau: float, edges: AbstractionEdges
) -> tuple[Tensor, Tensor, Tensor]:
    """Keep decisions → (kept weights (batch, E + F), node mask (batch, N), loss).

    The same estimator as ``MLPAbstractor.forward``'s torch path: hard straight-through
    binary Gumbel decisions, keep where ``soft`` (batch, E) exceeds 0.5, with gradient
    soft·(1 − soft)/tau into ``scores`` (``learners.networks.gumbel.logistic_relaxation`` gives
    soft; in eval mode soft = 1[score > 0] gives hard decisions and no gradient);
    a node lives while one of its scored edges is kept (gradient: the mean keep of its
    edges); kept scored weights are keep · mask_i · mask_j, forced (agent) edges the
    mask of their other end; loss Σ_r ‖A'_r‖_F averaged over the batch.
    """
    return _AbstractEdges.apply(scores, soft, tau, edges)


# ---------------------------------------------------------------------------------------
# The message sum of weighted edges (the R-GCN layer after the abstractor), pair by pair


@dataclass(frozen=True)
class MixingEdges:
    """A weighted edge list's structure as ``edge_aggregate`` reads it."""

    node: np.ndarray
    """int64 (E,) aggregating node i."""
    neighbour: np.ndarray
    """int64 (E,) node j it aggregates from."""
    relation: np.ndarray
    """int64 (E,) relation r."""
    num_nodes: int
    num_relations: int
    pair_node: np.ndarray
    """int64 (P,) node i of each distinct (i, j) pair with an edge, sorted by (i, j)."""
    pair_neighbour: np.ndarray
    """int64 (P,) node j of each pair."""
    pair_start: np.ndarray
    """int64 (P + 1,) the pair's edges are ``pair_edge[pair_start[p]:pair_start[p + 1]]``."""
    pair_edge: np.ndarray
    """int64 (E,) the edges (indices into the list above) grouped by pair."""

    @classmethod
    def build(
        cls,
        node: np.ndarray,
        neighbour: np.ndarray,
        relation: np.ndarray,
        num_nodes: int,
        num_relations: int,
    ) -> MixingEdges:
        """From the edge list; the pairs are grouped here."""
        key = node * num_nodes + neighbour
        order = np.argsort(key, kind="stable")
        pairs, counts = np.unique(key[order], return_counts=True)
        start = np.zeros(len(pairs) + 1, np.int64)
        start[1:] = np.cumsum(counts)
        return cls(
            node,
            neighbour,
            relation,
            num_nodes,
            num_relations,
            (pairs // num_nodes).astype(np.int64),
            (pairs % num_nodes).astype(np.int64),
            start,
            order.astype(np.int64),
        )


def _aggregate_forward(
    w: Array,
    comp: Array,
    p: Array,
    node: Array,
    rel: Array,
    pnode: Array,
    pnb: Array,
    pstart: Array,
    pedge: Array,
    degree: Array,
    inverse: Array,
    out: Array,
) -> None:  # pragma: no cover - numba
    # w (E, batch) edge-major, p (B, F, N, batch) projected states, batch innermost;
    # out (batch, N, F), zeros on entry (a node without edges aggregates nothing).
    relations, bases = comp.shape
    features = p.shape[1]
    edges, batch = w.shape
    for e in range(edges):  # the kept degree c_{i,r} and 1 / max(c, 1)
        slot = node[e] * relations + rel[e]
        for b in range(batch):
            degree[slot, b] += w[e, b]
    for s in range(degree.shape[0]):
        for b in range(batch):
            d = degree[s, b]
            inverse[s, b] = 1.0 / d if d >= 1.0 else 1.0
    m = np.empty((bases, batch), w.dtype)
    acc = np.zeros((features, batch), w.dtype)
    current = -1
    for q in range(pnode.shape[0]):
        i, j = pnode[q], pnb[q]
        if i != current:  # pairs are sorted by i: node i's sum is complete
            if current >= 0:
                for f in range(features):
                    for b in range(batch):
                        out[b, current, f] = acc[f, b]
            acc[:] = 0.0
            current = i
        m[:] = 0.0  # the pair's mixing: Σ over its edges of w / max(c, 1) · comp[r, k]
        for x in range(pstart[q], pstart[q + 1]):
            e = pedge[x]
            r = rel[e]
            slot = i * relations + r
            for k in range(bases):
                c = comp[r, k]
                for b in range(batch):
                    m[k, b] += w[e, b] * inverse[slot, b] * c
        for k in range(bases):
            for f in range(features):
                for b in range(batch):
                    acc[f, b] += m[k, b] * p[k, f, j, b]
    if current >= 0:
        for f in range(features):
            for b in range(batch):
                out[b, current, f] = acc[f, b]


def _aggregate_backward(
    g_out: Array,
    w: Array,
    comp: Array,
    p: Array,
    node: Array,
    rel: Array,
    pnode: Array,
    pnb: Array,
    pstart: Array,
    pedge: Array,
    degree: Array,
    inverse: Array,
    g_w: Array,
    g_comp: Array,
    g_p: Array,
) -> None:  # pragma: no cover - numba
    # Layouts as the forward; g_out (batch, N, F); g_w (E, batch); g_p zeros on entry.
    relations, bases = comp.shape
    features, batch = p.shape[1], p.shape[3]
    g_inverse = np.zeros(degree.shape, w.dtype)
    gi = np.empty((features, batch), w.dtype)
    m = np.empty((bases, batch), w.dtype)
    gm = np.empty((bases, batch), w.dtype)
    t = np.empty(batch, w.dtype)
    current = -1
    for q in range(pnode.shape[0]):
        i, j = pnode[q], pnb[q]
        if i != current:
            for f in range(features):
                for b in range(batch):
                    gi[f, b] = g_out[b, i, f]
            current = i
        m[:] = 0.0  # the pair's mixing: Σ over its edges of w / max(c, 1) · comp[r, k]
        for x in range(pstart[q], pstart[q + 1]):
            e = pedge[x]
            r = rel[e]
            slot = i * relations + r
            for k in range(bases):
                c = comp[r, k]
                for b in range(batch):
                    m[k, b] += w[e, b] * inverse[slot, b] * c
        first, last = pstart[q], pstart[q + 1]
        gm[:] = 0.0
        for k in range(bases):
            for f in range(features):
                for b in range(batch):
                    g = gi[f, b]
                    gm[k, b] += g * p[k, f, j, b]
                    g_p[k, f, j, b] += m[k, b] * g
        for s in range(first, last):  # m = Σ_e w_e / max(c, 1) · comp[r_e]
            e = pedge[s]
            r = rel[e]
            slot = i * relations + r
            t[:] = 0.0
            for k in range(bases):
                c = comp[r, k]
                acc = 0.0
                for b in range(batch):
                    t[b] += gm[k, b] * c
                    acc += gm[k, b] * w[e, b] * inverse[slot, b]
                g_comp[r, k] += acc
            for b in range(batch):
                g_w[e, b] = t[b] * inverse[slot, b]
                g_inverse[slot, b] += t[b] * w[e, b]
    for e in range(w.shape[0]):  # d(1 / max(c, 1)) / dc = −1 / c² where c ≥ 1 (torch's clamp)
        slot = node[e] * relations + rel[e]
        for b in range(batch):
            if degree[slot, b] >= 1.0:
                v = inverse[slot, b]
                g_w[e, b] -= g_inverse[slot, b] * v * v


class _EdgeAggregate(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, p: Tensor, w: Tensor, comp: Tensor, edges: MixingEdges) -> Tensor:
        batch, n = w.shape[0], edges.num_nodes
        weights, projected = _edge_major(w), _numpy(p)
        degree = np.zeros((n * edges.num_relations, batch), weights.dtype)
        inverse = np.empty_like(degree)
        out = torch.zeros(batch, n, p.shape[1], dtype=w.dtype)
        _kernels()["aggregate_forward"](
            weights,
            _numpy(comp),
            projected,
            edges.node,
            edges.relation,
            edges.pair_node,
            edges.pair_neighbour,
            edges.pair_start,
            edges.pair_edge,
            degree,
            inverse,
            out.numpy(),
        )
        # w itself (not its edge-major array, which may share its memory), so autograd's
        # version check catches an in-place change before the backward
        ctx.save_for_backward(
            p, w, comp.detach(), torch.from_numpy(degree), torch.from_numpy(inverse)
        )
        ctx.edges = edges
        return out

    @staticmethod
    def backward(ctx: Any, g_out: Tensor) -> tuple[Tensor | None, ...]:
        p, w, comp, degree, inverse = ctx.saved_tensors
        edges: MixingEdges = ctx.edges
        weights, projected = _edge_major(w), _numpy(p)
        g_w, g_comp = np.empty_like(weights), torch.zeros_like(comp)
        g_p = torch.zeros_like(p)
        _kernels()["aggregate_backward"](
            _numpy(g_out),
            weights,
            comp.numpy(),
            projected,
            edges.node,
            edges.relation,
            edges.pair_node,
            edges.pair_neighbour,
            edges.pair_start,
            edges.pair_edge,
            degree.numpy(),
            inverse.numpy(),
            g_w,
            g_comp.numpy(),
            g_p.numpy(),
        )
        return g_p, torch.from_numpy(g_w).t(), g_comp, None


def edge_aggregate(projected: Tensor, weight: Tensor, comp: Tensor, edges: MixingEdges) -> Tensor:
    """(batch, N, F) ``Σ_{e = (i, j, r)} w_e / max(c_{i,r}, 1) · Σ_k comp[r, k] P[k, :, j]``.

    The message sum of ``learners.networks.rgcn.RGCNLayer.propagate_edges``: ``projected``
    (B, F, N, batch) holds the node states through each basis, ``P[k, f, j, b] = (h_b
    V_k)[j, f]``; weight (batch, E), comp (R, B); c_{i,r} is the kept degree, the sum of
    the weights at (i, r). The arithmetic of the torch path's basis-mixed adjacency
    (batch, N, B·N) times P, pair by pair: each (i, j) with an edge mixes its relations'
    weights once, then adds its B basis rows, so the dense mixed adjacency is never
    stored and no operand is transposed per graph.
    """
    return _EdgeAggregate.apply(projected, weight, comp, edges)


def _kernels() -> dict[str, Any]:
    """The numba-compiled kernels, compiled (or loaded from numba's cache) on first use."""
    global _COMPILED
    if _COMPILED is None:
        if njit is None:  # pragma: no cover
            raise RuntimeError("numba is not installed: the fused edge kernels are unavailable")
        jit = njit(cache=True, fastmath=True, nogil=True)
        _COMPILED = {
            name: jit(fn)
            for name, fn in (
                ("scores_forward", _scores_forward),
                ("scores_backward", _scores_backward),
                ("abstract_forward", _abstract_forward),
                ("abstract_backward", _abstract_backward),
                ("aggregate_forward", _aggregate_forward),
                ("aggregate_backward", _aggregate_backward),
            )
        }
    return _COMPILED


_COMPILED: dict[str, Any] | None = None
