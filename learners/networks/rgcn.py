"""Batched relational graph convolution (R-GCN) with basis decomposition.

The view graphs of mjnav are small and fixed (49 nodes, up to 14 relations), so a layer
never loops over relations: the degree-normalised adjacency is mixed through the basis
coefficients once, and one or two large matmuls aggregate. The adjacency comes in three
forms, each with its own layout of the same layer:

- shared (R, N, N), the view graph of every observation: node-major states (N, batch,
  d), so each product is one matmul over the whole batch (``propagate_node_major``);
- per graph, dense (batch, R, N, N), possibly a float mask (``propagate``);
- per graph, a weighted edge list (``learners.networks.abstractors.KeptEdges``, the MLP
  abstractor's output): the mixed adjacency is scattered from the edges
  (``propagate_edges``; a fused kernel of ``learners.networks.edge_kernels`` sums the
  messages when the abstractor's edge list carries its structure).

Gradients flow through masks and edge weights, the degree normalisation included.

Convention (as in ``mjnav.world.graph``): ``A[b, r, i, j] = 1`` when j ∈ N_i^r, i.e. node i
aggregates from node j under relation r (PyG edge j → i).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import torch
from torch import Tensor, nn

from learners.networks import edge_kernels

SHARED_CHUNK = 512
"""Views per pass of a stack on a shared graph: a larger batch runs its layers block by
block (at 2,048 views, forward and backward of the paper policy's 8 layers took 1.2–1.3×
less time per view in blocks of 512, whose node states stay nearer the core; the
backward goes block by block too). 0: the whole batch at once."""

ACTIVATIONS: dict[str, Callable[[Tensor], Tensor]] = {
    "relu": torch.relu,
    "tanh": torch.tanh,
    "elu": nn.functional.elu,
}


def normalize_adjacency(adjacency: Tensor) -> Tensor:
    """Row-normalise each relation: ``Â[..., r, i, j] = A[..., r, i, j] / c_{i,r}``.

    ``c_{i,r} = Σ_j A[..., r, i, j]`` counts the neighbours that survive any mask; a node
    with none keeps a zero row (the clamp only avoids 0/0).
    """
    degree = adjacency.sum(dim=-1, keepdim=True).clamp_min(1.0)
    return adjacency / degree


@dataclass(frozen=True)
class PreparedAdjacency:
    """An adjacency laid out for the layers: relation-last, with inverse degrees.

    Normalisation is folded into the basis mixing (``M[i, j, k] = Σ_r A[i, j, r] ·
    a_rk / c_{i,r}``), so the (…, N, N, R) adjacency is read once per layer and never
    divided element by element: for a per-graph (masked) adjacency the division and its
    backward were 13% of a training step.
    """

    relation_last: Tensor
    """(..., N, N, R) 0/1 or float mask, ``[..., i, j, r] = A[..., r, i, j]``."""
    inverse_degree: Tensor
    """(..., N, R) 1 / c_{i,r} (0-degree rows keep 1; their sums are 0 anyway)."""


def prepare_adjacency(adjacency: Tensor) -> PreparedAdjacency:
    """(..., R, N, N) adjacency → ``PreparedAdjacency`` (a view, no copy when it can)."""
    relation_last = adjacency.movedim(-3, -1)
    degree = relation_last.sum(dim=-2)  # Σ_j, (..., N, R)
    return PreparedAdjacency(relation_last, 1.0 / degree.clamp_min(1.0))


class _SharedGraphLayer(torch.autograd.Function):
    """``RGCNLayer.propagate_node_major``'s layer, ReLU optional, with its own backward.

    Node-major h (N, batch, in). The bases' products H·V_k are written into one
    (B·N, batch·out) buffer, so the aggregation over the bases is one (N, B·N) product
    by it, accumulated into the root term and the bias (``addmm``); the backward is
    likewise one product for the gradient of all bases' H·V_k and one for the mixing.
    """

    @staticmethod
    def forward(
        ctx: Any,
        h: Tensor,
        mixed: Tensor,
        bases: Tensor,
        root: Tensor,
        bias: Tensor | None,
        relu: bool,
    ) -> Tensor:
        n, batch, d_in = h.shape
        b, d_out = bases.shape[0], bases.shape[-1]
        flat = h.reshape(n * batch, d_in)
        projected = flat.new_empty(b, n * batch, d_out)
        for k in range(b):
            torch.mm(flat, bases[k], out=projected[k])
        out = flat @ root if bias is None else torch.addmm(bias, flat, root)
        stacked = mixed.transpose(0, 1).reshape(n, b * n)  # [i, k·N + j] = M_k[i, j]
        out.view(n, batch * d_out).addmm_(stacked, projected.view(b * n, batch * d_out))
        if relu:
            out.relu_()
        ctx.save_for_backward(flat, projected, stacked, bases, root, out if relu else None)
        ctx.has_bias, ctx.shape = bias is not None, (n, batch, b, d_in, d_out)
        return out.view(n, batch, d_out)

    @staticmethod
    def backward(ctx: Any, grad: Tensor) -> tuple[Tensor | None, ...]:
        flat, projected, stacked, bases, root, out = ctx.saved_tensors
        n, batch, b, d_in, d_out = ctx.shape
        g = grad.reshape(n * batch, d_out)
        if out is not None:  # ReLU's backward: the gradient where the output is positive
            g = torch.ops.aten.threshold_backward(g, out, 0.0)
        g_rows = g.view(n, batch * d_out)
        g_projected = (stacked.t() @ g_rows).view(b, n * batch, d_out)
        g_stacked = g_rows @ projected.view(b * n, batch * d_out).t()
        g_mixed = g_stacked.view(n, b, n).transpose(0, 1)
        g_h = g @ root.t()
        for k in range(b):
            g_h.addmm_(g_projected[k], bases[k].t())
        flat_t = flat.t()
        g_bases = torch.stack([flat_t @ g_projected[k] for k in range(b)])
        g_root = flat_t @ g
        g_bias = g.sum(0) if ctx.has_bias else None
        return g_h.view(n, batch, d_in), g_mixed, g_bases, g_root, g_bias, None


class RGCNLayer(nn.Module):
    r"""One R-GCN layer (Schlichtkrull et al. 2018) on dense batched adjacency.

    .. math::
        h'_i = \sigma\Big(\sum_{r} \sum_{j \in N_i^r} \frac{1}{c_{i,r}} W_r h_j
               + W_0 h_i + b\Big), \qquad
        W_r = \sum_{k=1}^{B} a_{rk} V_k, \qquad c_{i,r} = |N_i^r|.

    Computed as ``Σ_j Σ_k M[i, j, k] (H V_k)[j]`` with ``M[..., k] = Σ_r a_rk Â_r``: the
    normalised adjacency is mixed through the basis coefficients (one matmul, B·R·N²),
    H is multiplied by all bases at once, and the double sum over (j, k) is one batched
    matmul of (N, N·B) by (N·B, out). No per-relation weight W_r is ever formed and
    nothing is copied on the way.

    Parameters follow PyG's ``RGCNConv`` (so weights can be copied across): ``bases``
    (B, in, out) = V_k acting as ``h @ V_k``, ``comp`` (R, B) = a_rk, ``root`` (in, out)
    = W_0, ``bias`` (out,).

    Args:
        in_channels: node feature size d_in.
        out_channels: node feature size d_out.
        num_relations: R, the relation axis of the adjacency.
        num_bases: B, number of basis matrices (1 ≤ B; B = R is as expressive as full W_r).
        bias: add a learnt bias b (the paper's formula has none; PyG's default has one).
        activation: σ, one of ``ACTIVATIONS`` or None for the identity.
    """

    def __init__(
        self,
        in_channels: int,
        out_channels: int,
        num_relations: int,
        num_bases: int,
        bias: bool = True,
        activation: str | None = "relu",
    ):
        super().__init__()
        for name, value in (
            ("in_channels", in_channels),
            ("out_channels", out_channels),
            ("num_relations", num_relations),
            ("num_bases", num_bases),
        ):
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{name}={value!r} is invalid: expected a positive integer")
        if activation is not None and activation not in ACTIVATIONS:
            raise ValueError(
                f"activation={activation!r} is unknown: expected None or one of {sorted(ACTIVATIONS)}"
            )
        self.in_channels = in_channels
        self.out_channels = out_channels
        self.num_relations = num_relations
        self.num_bases = num_bases
        self.activation = activation
        self.bases = nn.Parameter(torch.empty(num_bases, in_channels, out_channels))
        self.comp = nn.Parameter(torch.empty(num_relations, num_bases))
        self.root = nn.Parameter(torch.empty(in_channels, out_channels))
        self.bias = nn.Parameter(torch.empty(out_channels)) if bias else None
        self.reset_parameters()

    def reset_parameters(self) -> None:
        """Glorot-uniform bases and root weight, zero bias; small basis coefficients.

        PyG draws ``comp`` Glorot too, which makes Σ_r W_r grow with R: the relations'
        neighbour means are strongly correlated, so their terms add up and a deep stack
        on 14 relations doubles its activations at every layer. Drawing a_rk with
        variance 1 / (R·B) keeps Σ_r W_r at the scale of one basis, so node states keep
        their scale through the paper's 8 layers.
        """
        for weight in (self.bases, self.root):
            fan_in, fan_out = weight.shape[-2], weight.shape[-1]
            bound = math.sqrt(6.0 / (fan_in + fan_out))
            nn.init.uniform_(weight, -bound, bound)
        bound = math.sqrt(3.0 / (self.num_relations * self.num_bases))
        nn.init.uniform_(self.comp, -bound, bound)
        if self.bias is not None:
            nn.init.zeros_(self.bias)

    def relation_weights(self) -> Tensor:
        """W_r = Σ_k a_rk V_k, shape (R, in, out) (acting as ``h @ W_r``)."""
        return (self.comp @ self.bases.flatten(1)).view(
            self.num_relations, self.in_channels, self.out_channels
        )

    def forward(self, h: Tensor, adjacency: Tensor) -> Tensor:
        """h (batch, N, in), adjacency (batch, R, N, N) or shared (R, N, N) → (batch, N, out)."""
        return self.propagate(h, prepare_adjacency(adjacency))

    def propagate(self, h: Tensor, prepared: PreparedAdjacency) -> Tensor:
        """The layer on an adjacency already passed through ``prepare_adjacency``."""
        n, r = prepared.relation_last.shape[-2], prepared.relation_last.shape[-1]
        if r != self.num_relations or h.shape[-1] != self.in_channels or h.shape[-2] != n:
            raise ValueError(
                f"expected h (..., {n}, {self.in_channels}) and prepared adjacency (..., N, N, "
                f"{self.num_relations}); got h {tuple(h.shape)}, adjacency "
                f"{tuple(prepared.relation_last.shape)}"
            )
        comp = prepared.inverse_degree.unsqueeze(-1) * self.comp  # (..., N, R, B)
        mixed = (prepared.relation_last @ comp).flatten(-2)  # (..., N, N·B), index (j, k)
        projected = (h @ self.bases.transpose(0, 1).flatten(1)).unflatten(
            -1, (-1, self.out_channels)
        )
        out = mixed @ projected.flatten(-3, -2) + h @ self.root  # projected: (..., N·B, out)
        if self.bias is not None:
            out = out + self.bias
        return out if self.activation is None else ACTIVATIONS[self.activation](out)

    def propagate_edges(self, h: Tensor, edges: Any, inverse_degree: Tensor | None) -> Tensor:
        """The layer on per-graph weighted edge lists (``learners.networks.abstractors.KeptEdges``).

        h (batch, N, in); ``inverse_degree`` (batch, N·R) is 1 / c_{i,r} of the kept
        edges (``edge_inverse_degree``; None when ``fused_mixing(edges, h)``: the kernel
        takes the degrees itself). With the fused kernel the bases' products of h are
        laid out feature-major with the batch last, (B, out, N, batch), and
        ``learners.networks.edge_kernels.edge_aggregate`` sums the messages pair by pair
        (at batch 512 the forward and backward took 1.2× less time than scattering the
        mixed adjacency and one ``bmm``, whose backward copied every graph's transposed
        matrix). The torch path scatters the basis-mixed adjacency (batch, N, B·N) from
        the E edges (E·B values per graph instead of a (N, N, R) dense mask), then one
        batched matmul aggregates.
        """
        batch, n = h.shape[0], h.shape[1]
        b, r = self.num_bases, self.num_relations
        if fused_mixing(edges, h):
            weights = self.bases.transpose(1, 2).reshape(b * self.out_channels, -1)
            states = h.permute(2, 1, 0).reshape(self.in_channels, n * batch)
            projected = (weights @ states).view(b, self.out_channels, n, batch)
            messages = edge_kernels.edge_aggregate(projected, edges.weight, self.comp, edges.mixing)
            out = torch.addmm(messages.view(batch * n, -1), h.reshape(batch * n, -1), self.root)
            out = out.view(batch, n, self.out_channels)
        else:
            if inverse_degree is None:
                inverse_degree = edge_inverse_degree(edges)
            slot = edges.node * r + edges.relation  # (E,)
            coef = (edges.weight * inverse_degree.index_select(1, slot)).unsqueeze(-1)
            coef = coef * self.comp.index_select(0, edges.relation)  # (batch, E, B)
            k = torch.arange(b, device=h.device)
            flat = ((edges.node[:, None] * b + k) * n + edges.neighbour[:, None]).flatten()
            mixed = coef.new_zeros(batch, n * b * n).index_add(1, flat, coef.flatten(1))
            projected = torch.matmul(h.unsqueeze(1), self.bases)  # (batch, B, N, out)
            out = mixed.view(batch, n, b * n) @ projected.flatten(1, 2) + h @ self.root
        if self.bias is not None:
            out = out + self.bias
        return out if self.activation is None else ACTIVATIONS[self.activation](out)

    def shared_mixing(self, normalized: Tensor) -> Tensor:
        """(B, N, N) basis-mixed normalised adjacency ``M_k = Σ_r a_rk Â_r`` of a shared
        graph, from its row-normalised (R, N, N) adjacency Â."""
        r, n = normalized.shape[0], normalized.shape[-1]
        return (self.comp.t() @ normalized.reshape(r, n * n)).view(self.num_bases, n, n)

    def propagate_node_major(self, h: Tensor, mixed: Tensor) -> Tensor:
        """The layer on node-major states h (N, batch, in) of one graph shared by the batch.

        ``mixed`` is ``shared_mixing``'s (B, N, N). Every product is a plain matmul on
        contiguous operands (``_SharedGraphLayer``): H·V_k (N·batch, out) per basis,
        written side by side into one (B·N, batch·out) buffer, then the bases' mixings
        side by side, (N, B·N), by it, added to the root term and the bias in place; so
        nothing is broadcast, permuted or copied per batch element (the batch-major path
        ran its shared-graph aggregation as a broadcast matmul that copied the adjacency
        for every graph: 8 layers of it held the paper policy to ~800 steps/s). Against
        one product per basis and their sums: 1.13× the encoder's forward and backward
        at 512 views, 1.24× its no-gradient forward at 128.
        """
        n = h.shape[0]
        if h.shape[-1] != self.in_channels or mixed.shape != (self.num_bases, n, n):
            raise ValueError(
                f"expected h (N, batch, {self.in_channels}) and mixing ({self.num_bases}, N, N); "
                f"got h {tuple(h.shape)}, mixing {tuple(mixed.shape)}"
            )
        relu = self.activation == "relu"
        out = _SharedGraphLayer.apply(h, mixed, self.bases, self.root, self.bias, relu)
        return out if relu or self.activation is None else ACTIVATIONS[self.activation](out)

    def extra_repr(self) -> str:
        return (
            f"{self.in_channels}, {self.out_channels}, num_relations={self.num_relations}, "
            f"num_bases={self.num_bases}, bias={self.bias is not None}, "
            f"activation={self.activation}"
        )


def fused_mixing(edges: Any, h: Tensor) -> bool:
    """Whether a weighted edge list is mixed by ``learners.networks.edge_kernels`` (its abstractor
    asked for it and the tensors allow it)."""
    mixing = getattr(edges, "mixing", None)
    return mixing is not None and edge_kernels.fused_available(h, edges.weight)


def edge_inverse_degree(edges: Any) -> Tensor:
    """(batch, N·R) 1 / c_{i,r} of weighted edge lists (0-degree slots keep 1)."""
    slots = edges.num_nodes * edges.num_relations
    degree = edges.weight.new_zeros(edges.weight.shape[0], slots)
    degree = degree.index_add(1, edges.node * edges.num_relations + edges.relation, edges.weight)
    return 1.0 / degree.clamp_min(1.0)


class RGCN(nn.Module):
    """A stack of ``RGCNLayer``: in → hidden → … → out, σ between layers.

    The adjacency is normalised once for the whole stack (it is the same at every layer).

    Args:
        in_channels: input node feature size.
        hidden_channels: size of every intermediate layer.
        num_relations: R.
        num_layers: depth (the paper uses 8).
        num_bases: B of every layer.
        out_channels: size of the last layer; default ``hidden_channels``.
        activation: σ of every layer.
        final_activation: apply σ after the last layer too (False gives raw outputs,
            e.g. autoencoder latents).
        residual: add each layer's input to its output where the sizes match
            (``h ← h + layer(h)``). Without it, a deep stack of degree-normalised means
            smooths the view: 8 plain layers learnt nothing where an MLP over the same
            tiles learnt (results/learning_probes.md); the skip path keeps every node's
            own tile in its state, so depth adds context instead of washing it out.
        norm: a LayerNorm (no affine) over each node's state after every layer (after
            the residual sum). Without it the residual sums grow with depth, most of
            them the same for every view, and an 8-layer policy stayed at random level
            long after the flat encoder had left it (results/learning_probes.md, probes
            23–24).
    """

    def __init__(
        self,
        in_channels: int,
        hidden_channels: int,
        num_relations: int,
        num_layers: int = 8,
        num_bases: int = 4,
        out_channels: int | None = None,
        activation: str | None = "relu",
        final_activation: bool = True,
        residual: bool = False,
        norm: bool = False,
    ):
        super().__init__()
        if isinstance(num_layers, bool) or not isinstance(num_layers, int) or num_layers < 1:
            raise ValueError(f"num_layers={num_layers!r} is invalid: expected a positive integer")
        out = hidden_channels if out_channels is None else out_channels
        sizes = [in_channels] + [hidden_channels] * (num_layers - 1) + [out]
        self.layers = nn.ModuleList(
            RGCNLayer(
                sizes[k],
                sizes[k + 1],
                num_relations,
                num_bases,
                activation=activation if (k < num_layers - 1 or final_activation) else None,
            )
            for k in range(num_layers)
        )
        self.in_channels, self.out_channels = in_channels, out
        self.num_relations = num_relations
        self.residual = residual
        self.norms = (
            nn.ModuleList(nn.LayerNorm(size, elementwise_affine=False) for size in sizes[1:])
            if norm
            else None
        )

    def reset_parameters(self) -> None:
        for layer in self.layers:
            layer.reset_parameters()

    def forward(self, h: Tensor, adjacency: Any) -> Tensor:
        """h (batch, N, in) → (batch, N, out) on adjacency (batch, R, N, N), shared
        (R, N, N), or per-graph weighted edges (``learners.networks.abstractors.KeptEdges``)."""
        if not isinstance(adjacency, Tensor):  # a per-graph weighted edge list
            inverse_degree = None if fused_mixing(adjacency, h) else edge_inverse_degree(adjacency)
            for k, layer in enumerate(self.layers):
                h = self._update(k, h, layer.propagate_edges(h, adjacency, inverse_degree))
            return h
        if adjacency.dim() == 3:  # one graph for the whole batch: node-major, large matmuls
            normalized = normalize_adjacency(adjacency)
            mixed = [layer.shared_mixing(normalized) for layer in self.layers]
            chunk = SHARED_CHUNK
            parts = h.split(chunk) if 0 < chunk < h.shape[0] else (h,)
            outs = []
            for part in parts:
                x = part.transpose(0, 1)
                for k, layer in enumerate(self.layers):
                    x = self._update(k, x, layer.propagate_node_major(x, mixed[k]))
                outs.append(x.transpose(0, 1))
            return outs[0] if len(outs) == 1 else torch.cat(outs)
        prepared = prepare_adjacency(adjacency)
        for k, layer in enumerate(self.layers):
            h = self._update(k, h, layer.propagate(h, prepared))
        return h

    def _update(self, k: int, h: Tensor, out: Tensor) -> Tensor:
        """Layer k's new states: the residual sum (where sizes match), then the norm."""
        h = h + out if self.residual and out.shape == h.shape else out
        return h if self.norms is None else self.norms[k](h)
