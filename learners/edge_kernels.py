"""Fused CPU kernels for the MLP abstractor's per-edge work (numba), with their gradients.

The MLP abstractor (``learners.abstractors.MLPAbstractor``) and the R-GCN layer after
it work on ~5,300 edges of every view graph. Written as torch expressions, each step is
a pass over a (batch, edges) or (batch, node pairs, hidden) tensor, and a training
step of the paper's policy spent most of its time in those passes: at batch 64 on one
core, the edge scoring took 24 ms forward and backward, the node removal and kept
graph with the post R-GCN layer another ~25 ms, against 14 ms for the whole 8-layer
encoder. The kernels here do the same arithmetic in one loop each, keeping the
per-pair hidden layer in registers:

- ``edge_scores``: the scoring MLP's hidden layer relu(t_i + s_j) per node pair and the
  per-relation output units of that pair's edges (``MLPAbstractor.edge_scores``);
- ``abstract_edges``: the binary straight-through Gumbel decisions, node removal, the
  kept edge weights and the Frobenius loss (``MLPAbstractor.forward``);
- ``mixed_adjacency``: the basis-mixed, degree-normalised adjacency of weighted edges
  that ``learners.rgcn.RGCNLayer.propagate_edges`` multiplies with.

Each is a ``torch.autograd.Function`` with a hand-written backward; the torch
expressions they replace stay in the modules above as the reference (used where
``fused_available`` is False: numba missing, tensors off the CPU or not float32/64),
and ``tests/learners/test_edge_kernels.py`` checks values and gradients against them.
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
    def build(cls, pair_source: Tensor, pair_target: Tensor, pair_relation: Tensor,
              edge_pair: Tensor) -> PairEdges:  # fmt: skip
        """From each scored edge's pair index and relation (edge order = score columns)."""
        edge_pair, pair_relation = edge_pair.cpu(), pair_relation.cpu()
        order = torch.argsort(edge_pair, stable=True)
        counts = torch.bincount(edge_pair, minlength=len(pair_source))
        start = torch.zeros(len(pair_source) + 1, dtype=torch.int64)
        start[1:] = torch.cumsum(counts, 0)
        as_numpy = lambda t: t.cpu().numpy().astype(np.int64)  # noqa: E731
        return cls(as_numpy(pair_source), as_numpy(pair_target), as_numpy(start),
                   as_numpy(pair_relation[order]), as_numpy(order))  # fmt: skip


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
    batch, hidden = t.shape[0], t.shape[2]
    x = np.empty(hidden, t.dtype)
    for b in range(batch):
        for p in range(pi.shape[0]):
            i, j = pi[p], pj[p]
            for k in range(hidden):
                v = t[b, i, k] + s[b, j, k]
                x[k] = v if v > 0 else 0.0
            for q in range(start[p], start[p + 1]):
                r = rel[q]
                acc = bias[r]
                for k in range(hidden):
                    acc += w[r, k] * x[k]
                out[b, col[q]] = acc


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
    batch, hidden = t.shape[0], t.shape[2]
    edges = rel.shape[0]
    x = np.empty(hidden, t.dtype)
    gx = np.empty(hidden, t.dtype)
    # Per-edge accumulators of the weight gradient: summing straight into gw[r] would
    # make every edge wait on the previous edge of its relation.
    acc_w = np.zeros((edges, hidden), t.dtype)
    acc_b = np.zeros(edges, t.dtype)
    for b in range(batch):
        for p in range(pi.shape[0]):
            i, j = pi[p], pj[p]
            for k in range(hidden):
                v = t[b, i, k] + s[b, j, k]
                x[k] = v if v > 0 else 0.0
                gx[k] = 0.0
            for q in range(start[p], start[p + 1]):
                r = rel[q]
                g = grad[b, col[q]]
                acc_b[q] += g
                for k in range(hidden):
                    acc_w[q, k] += g * x[k]
                    gx[k] += g * w[r, k]
            for k in range(hidden):
                d = gx[k] if x[k] > 0 else 0.0  # branch-free: the sign is a coin flip
                gt[b, i, k] += d
                gs[b, j, k] += d
    for q in range(edges):
        r = rel[q]
        gb[r] += acc_b[q]
        for k in range(hidden):
            gw[r, k] += acc_w[q, k]


class _EdgeScores(torch.autograd.Function):
    @staticmethod
    def forward(
        ctx: Any, t: Tensor, s: Tensor, w: Tensor, bias: Tensor, pairs: PairEdges
    ) -> Tensor:
        t, s = t.detach().contiguous(), s.detach().contiguous()
        out = t.new_empty(t.shape[0], len(pairs.column))
        _kernels()["scores_forward"](t.numpy(), s.numpy(), _numpy(w), _numpy(bias),
                                     pairs.pair_source, pairs.pair_target, pairs.start,
                                     pairs.relation, pairs.column, out.numpy())  # fmt: skip
        ctx.save_for_backward(t, s, w.detach())
        ctx.pairs = pairs
        return out

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> tuple[Tensor | None, ...]:
        t, s, w = ctx.saved_tensors
        pairs: PairEdges = ctx.pairs
        gt, gs, gw = torch.zeros_like(t), torch.zeros_like(s), torch.zeros_like(w)
        gb = w.new_zeros(w.shape[0])
        _kernels()["scores_backward"](t.numpy(), s.numpy(), w.numpy(), pairs.pair_source,
                                      pairs.pair_target, pairs.start, pairs.relation,
                                      pairs.column, _numpy(grad), gt.numpy(), gs.numpy(),
                                      gw.numpy(), gb.numpy())  # fmt: skip
        return gt, gs, gw, gb, None


def edge_scores(target: Tensor, source: Tensor, weight: Tensor, bias: Tensor,
                pairs: PairEdges) -> Tensor:  # fmt: skip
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
    batch, scored = soft.shape
    forced = fother.shape[0]
    nodes = node_mask.shape[1]
    kept_ends = np.zeros(nodes, np.float64)
    squares = np.zeros(norms.shape[1], np.float64)
    for b in range(batch):
        kept_ends[:] = 0.0
        for e in range(scored):
            p = soft[b, e]
            hard = 1.0 if p > 0.5 else 0.0
            dsoft[b, e] = p * (1.0 - p) / tau  # d soft / d score
            keep[b, e] = hard
            kept_ends[src[e]] += hard
            kept_ends[tgt[e]] += hard
        for n in range(nodes):
            node_mask[b, n] = 1.0 if kept_ends[n] > 0 else 0.0
        node_mask[b, centre] = 1.0
        squares[:] = 0.0
        for e in range(scored):
            kept = keep[b, e] * node_mask[b, src[e]] * node_mask[b, tgt[e]]
            weight[b, e] = kept
            squares[rel[e]] += kept * kept
        for f in range(forced):
            kept = node_mask[b, fother[f]]
            weight[b, scored + f] = kept
            squares[frel[f]] += kept * kept
        for r in range(squares.shape[0]):
            norms[b, r] = math.sqrt(squares[r] + 1e-12)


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
    batch, scored = g_scores.shape
    forced = fother.shape[0]
    nodes = degree.shape[0]
    g_node = np.empty(nodes, np.float64)
    scale = g_loss / batch  # the loss is the batch mean of Σ_r ‖A'_r‖_F
    for b in range(batch):
        for n in range(nodes):
            g_node[n] = g_mask[b, n]
        for f in range(forced):  # forced weight = mask of the other end
            g_node[fother[f]] += (
                g_weight[b, scored + f] + scale * weight[b, scored + f] / norms[b, frel[f]]
            )
        for e in range(scored):  # kept = keep · mask_i · mask_j
            i, j = src[e], tgt[e]
            g_kept = g_weight[b, e] + scale * weight[b, e] / norms[b, rel[e]]
            mi, mj = node_mask[b, i], node_mask[b, j]
            g_scores[b, e] = g_kept * mi * mj  # d/d keep so far
            g_node[i] += g_kept * keep[b, e] * mj
            g_node[j] += g_kept * keep[b, e] * mi
        for n in range(nodes):  # mask = alive + (mean keep − its detached value)
            g_node[n] /= degree[n]
        for e in range(scored):  # keep = hard + soft − detached soft
            g_scores[b, e] = (g_scores[b, e] + g_node[src[e]] + g_node[tgt[e]]) * dsoft[b, e]


class _AbstractEdges(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, scores: Tensor, soft: Tensor, tau: float,
                edges: AbstractionEdges) -> tuple[Tensor, Tensor, Tensor]:  # fmt: skip
        soft = soft.detach().contiguous()
        batch, scored = soft.shape
        weight = soft.new_empty(batch, scored + len(edges.forced_other))
        node_mask = soft.new_empty(batch, edges.num_nodes)
        keep, dsoft = torch.empty_like(soft), torch.empty_like(soft)
        norms = soft.new_empty(batch, edges.num_relations)
        _kernels()["abstract_forward"](
            soft.numpy(), float(tau), edges.source, edges.target, edges.relation,
            edges.forced_other, edges.forced_relation, edges.num_nodes // 2, keep.numpy(),
            weight.numpy(), node_mask.numpy(), dsoft.numpy(), norms.numpy(),
        )  # fmt: skip
        ctx.save_for_backward(keep, weight, node_mask, dsoft, norms)
        ctx.edges = edges
        return weight, node_mask, norms.sum(-1).mean()

    @staticmethod
    def backward(ctx: Any, g_weight: Tensor | None, g_mask: Tensor | None,
                 g_loss: Tensor | None) -> tuple[Tensor | None, ...]:  # fmt: skip
        keep, weight, node_mask, dsoft, norms = ctx.saved_tensors
        edges: AbstractionEdges = ctx.edges
        g_weight = torch.zeros_like(weight) if g_weight is None else g_weight
        g_mask = torch.zeros_like(node_mask) if g_mask is None else g_mask
        g_scores = torch.empty_like(keep)
        _kernels()["abstract_backward"](
            _numpy(g_weight), _numpy(g_mask), 0.0 if g_loss is None else float(g_loss),
            keep.numpy(), weight.numpy(), node_mask.numpy(), dsoft.numpy(), norms.numpy(),
            edges.source, edges.target, edges.relation, edges.forced_other,
            edges.forced_relation, edges.degree, g_scores.numpy(),
        )  # fmt: skip
        return g_scores, None, None, None


def abstract_edges(scores: Tensor, soft: Tensor, tau: float,
                   edges: AbstractionEdges) -> tuple[Tensor, Tensor, Tensor]:  # fmt: skip
    """Keep decisions → (kept weights (batch, E + F), node mask (batch, N), loss).

    The same estimator as ``MLPAbstractor.forward``'s torch path: hard straight-through
    binary Gumbel decisions, keep where ``soft`` (batch, E) exceeds 0.5, with gradient
    soft·(1 − soft)/tau into ``scores`` (``learners.gumbel.logistic_relaxation`` gives
    soft; in eval mode soft = 1[score > 0] gives hard decisions and no gradient);
    a node lives while one of its scored edges is kept (gradient: the mean keep of its
    edges); kept scored weights are keep · mask_i · mask_j, forced (agent) edges the
    mask of their other end; loss Σ_r ‖A'_r‖_F averaged over the batch.
    """
    return _AbstractEdges.apply(scores, soft, tau, edges)


# ---------------------------------------------------------------------------------------
# Basis-mixed normalised adjacency of weighted edges (the post R-GCN layer)


@dataclass(frozen=True)
class MixingEdges:
    """A weighted edge list's structure as ``mixed_adjacency`` reads it."""

    node: np.ndarray
    """int64 (E,) aggregating node i."""
    neighbour: np.ndarray
    """int64 (E,) node j it aggregates from."""
    relation: np.ndarray
    """int64 (E,) relation r."""
    num_nodes: int
    num_relations: int


def _mixing_forward(
    w: Array, comp: Array, node: Array, nb: Array, rel: Array, n: int, degree: Array, out: Array
) -> None:  # pragma: no cover - numba
    batch, edges = w.shape
    relations, bases = comp.shape
    for b in range(batch):
        for e in range(edges):
            degree[b, node[e] * relations + rel[e]] += w[b, e]
        for e in range(edges):
            i, r = node[e], rel[e]
            d = degree[b, i * relations + r]
            c = w[b, e] / d if d >= 1.0 else w[b, e]  # 1 / max(degree, 1)
            for k in range(bases):
                out[b, (i * bases + k) * n + nb[e]] += c * comp[r, k]


def _mixing_backward(
    g_out: Array,
    w: Array,
    comp: Array,
    node: Array,
    nb: Array,
    rel: Array,
    n: int,
    degree: Array,
    g_w: Array,
    g_comp: Array,
) -> None:  # pragma: no cover - numba
    batch, edges = w.shape
    relations, bases = comp.shape
    g_inv = np.zeros(n * relations, np.float64)
    acc = np.zeros((edges, bases), np.float64)  # per edge, so no edge waits on another
    for b in range(batch):
        g_inv[:] = 0.0
        for e in range(edges):
            i, r = node[e], rel[e]
            slot = i * relations + r
            d = degree[b, slot]
            inv = 1.0 / d if d >= 1.0 else 1.0
            t = 0.0
            for k in range(bases):
                g = g_out[b, (i * bases + k) * n + nb[e]]
                t += g * comp[r, k]
                acc[e, k] += g * w[b, e] * inv
            g_w[b, e] = t * inv
            g_inv[slot] += t * w[b, e]
        for e in range(edges):  # d(1 / max(d, 1)) / dd = −1 / d² where d ≥ 1 (torch's clamp)
            d = degree[b, node[e] * relations + rel[e]]
            if d >= 1.0:
                g_w[b, e] -= g_inv[node[e] * relations + rel[e]] / (d * d)
    for e in range(edges):
        for k in range(bases):
            g_comp[rel[e], k] += acc[e, k]


class _MixedAdjacency(torch.autograd.Function):
    @staticmethod
    def forward(ctx: Any, w: Tensor, comp: Tensor, edges: MixingEdges) -> Tensor:
        w = w.detach().contiguous()
        batch, n, bases = w.shape[0], edges.num_nodes, comp.shape[1]
        degree = w.new_zeros(batch, n * edges.num_relations)
        out = w.new_zeros(batch, n * bases * n)
        _kernels()["mixing_forward"](w.numpy(), _numpy(comp), edges.node, edges.neighbour,
                                     edges.relation, n, degree.numpy(), out.numpy())  # fmt: skip
        ctx.save_for_backward(w, comp.detach(), degree)
        ctx.edges = edges
        return out.view(batch, n, bases * n)

    @staticmethod
    def backward(ctx: Any, g_out: Tensor) -> tuple[Tensor | None, ...]:
        w, comp, degree = ctx.saved_tensors
        edges: MixingEdges = ctx.edges
        g_w, g_comp = torch.empty_like(w), torch.zeros_like(comp)
        _kernels()["mixing_backward"](_numpy(g_out).reshape(len(w), -1), w.numpy(), comp.numpy(), edges.node,
                                      edges.neighbour, edges.relation, edges.num_nodes,
                                      degree.numpy(), g_w.numpy(), g_comp.numpy())  # fmt: skip
        return g_w, g_comp, None


def mixed_adjacency(weight: Tensor, comp: Tensor, edges: MixingEdges) -> Tensor:
    """(batch, N, B·N) ``M[b, i, k·N + j] = Σ_{e = (i, j, r)} w_e / max(c_{i,r}, 1) · comp[r, k]``.

    ``c_{i,r} = Σ_{e at (i, r)} w_e`` is the kept degree: the mixing of
    ``learners.rgcn.RGCNLayer.propagate_edges`` with its ``edge_inverse_degree``.
    """
    return _MixedAdjacency.apply(weight, comp, edges)


def _kernels() -> dict[str, Any]:
    """The numba-compiled kernels, compiled (or loaded from numba's cache) on first use."""
    global _COMPILED
    if _COMPILED is None:
        if njit is None:  # pragma: no cover
            raise RuntimeError("numba is not installed: the fused edge kernels are unavailable")
        jit = njit(cache=True, fastmath=True, nogil=True)
        _COMPILED = {
            name: jit(fn) for name, fn in (
                ("scores_forward", _scores_forward), ("scores_backward", _scores_backward),
                ("abstract_forward", _abstract_forward),
                ("abstract_backward", _abstract_backward),
                ("mixing_forward", _mixing_forward), ("mixing_backward", _mixing_backward),
            )
        }  # fmt: skip
    return _COMPILED


_COMPILED: dict[str, Any] | None = None
