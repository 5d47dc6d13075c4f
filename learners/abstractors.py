"""Graph abstractors: what of the relational view graph the policy gets to see.

Stages of one agent's perception (``learners.policy.GraphEncoder`` runs them)::

    tiles ─► node features X (N, 7) + Table I adjacency A (R, N, N)      [mjnav.graph]
          ─► R-GCN encoder, 8 layers  ─► node states H (N, d)            [learners.rgcn]
          ─► abstractor(H, A, X)      ─► nodes Z, kept adjacency A', node mask, loss
          ─► R-GCN on (Z, A'), ``post_layers`` (default 1)
          ─► readout: [Z'_self ‖ mean of Z' over the masked nodes] ─► policy heads

The abstractor sits after the encoder because the paper scores edges "based on the
aggregated graph processed through the R-GCN": by then every node state already holds
its neighbourhood, so dropping nodes loses little (Sec. III-A). The R-GCN after it is
what makes the kept adjacency matter to the policy: message passing runs on A' only,
so the policy loss reaches the keep/drop scores through the degree-normalised
aggregation as well as the abstraction loss does.

Abstractors (``make_abstractor``):

- ``none``: Z = H, A' = A, every node in the readout, no loss.
- ``mlp``: an MLP scores each edge (r, i, j) of A from [h_i, h_j, h_self, e_r]; a hard
  straight-through Gumbel-softmax over (keep, drop) samples the mask; edges touching the
  agent's own node (the centre, index N // 2) are always kept; nodes left with no edge
  leave the readout. Loss: Σ_r ‖A'_r‖_F (the paper's Sec. IV-A), averaged over the batch.
- ``rgae``: a relational graph autoencoder: a 2-layer R-GCN encodes H to small latents
  Z; a decoder scores every relation's adjacency bilinearly, ``z_iᵀ D_r z_j``, and
  predicts each node's tile class from z_i. Loss: mean BCE of the adjacency plus cross
  entropy of the classes. The policy reads Z on the unchanged graph.

Randomness: only ``mlp`` samples, from the ``generator`` its forward takes (torch's
seeded global RNG when None). In eval mode (``.eval()``) it keeps the edges whose keep
score is positive, without noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from learners.gumbel import binary_gumbel_st
from learners.rgcn import RGCN


@dataclass(frozen=True)
class AbstractedGraph:
    """What an abstractor hands on: nodes, kept adjacency, readout mask and its loss."""

    nodes: Tensor
    """(batch, N, d_out) node states the later stages read."""
    adjacency: Tensor
    """(batch, R, N, N) kept adjacency (float, may carry straight-through gradients),
    or the shared (R, N, N) input when nothing was dropped."""
    node_mask: Tensor
    """(batch, N) 1.0 for nodes in the readout, 0.0 for nodes that dropped out."""
    loss: Tensor
    """Scalar abstraction loss, unweighted (the policy loss adds it with a coefficient)."""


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
        generator: torch.Generator | None = None,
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


class MLPAbstractor(nn.Module):
    """Keeps or drops every relational edge by a learnt score (see the module docstring).

    Args:
        channels: size of the R-GCN node states it scores from (and passes on).
        num_relations: R; each relation has a learnt embedding.
        hidden: width of the scoring MLP's hidden layer.
        relation_dim: size of the relation embedding e_r.
        tau: Gumbel-softmax temperature of the backward relaxation.
    """

    def __init__(
        self,
        channels: int,
        num_relations: int,
        hidden: int = 16,
        relation_dim: int = 8,
        tau: float = 1.0,
    ):
        super().__init__()
        if not tau > 0:
            raise ValueError(f"tau={tau!r} is invalid: expected a positive temperature")
        self.out_channels = channels
        self.tau = tau
        self.relation_embedding = nn.Embedding(num_relations, relation_dim)
        # First layer of the MLP on [h_i, h_j, h_self, e_r], split by input so it is
        # computed per node and per relation, then broadcast over the edges.
        self.target = nn.Linear(channels, hidden)
        self.source = nn.Linear(channels, hidden, bias=False)
        self.own = nn.Linear(channels, hidden, bias=False)
        self.relation = nn.Linear(relation_dim, hidden, bias=False)
        self.out = nn.Linear(hidden, 1)

    def edge_scores(self, h: Tensor, r: Tensor, i: Tensor, j: Tensor) -> Tensor:
        """Keep logit of the edges (r[e], i[e], j[e]) for every graph: (batch, E)."""
        own = self.own(h[:, h.shape[1] // 2])[:, None]  # (batch, 1, hidden)
        relation = self.relation(self.relation_embedding(r))  # (E, hidden)
        pre = self.target(h)[:, i] + self.source(h)[:, j] + own + relation
        return self.out(torch.relu(pre)).squeeze(-1)

    def keep_mask(self, scores: Tensor, generator: torch.Generator | None) -> Tensor:
        """Hard 0/1 keep decisions with straight-through gradients (batch, E)."""
        if not self.training:
            return (scores > 0).to(scores.dtype)
        return binary_gumbel_st(scores, self.tau, generator)  # Gumbel-softmax on (keep, drop)

    def forward(
        self,
        h: Tensor,
        adjacency: Tensor,
        features: Tensor,
        generator: torch.Generator | None = None,
    ) -> AbstractedGraph:
        batch, n = h.shape[0], h.shape[1]
        # Only existing edges are scored: the union over the batch (one pattern for views).
        pattern = adjacency if adjacency.dim() == 3 else adjacency.amax(0)
        r, i, j = pattern.nonzero(as_tuple=True)
        keep = self.keep_mask(self.edge_scores(h, r, i, j), generator)
        forced = self_edges(pattern.shape[0], n, h.device)[r, i, j]
        keep = torch.where(forced, torch.ones_like(keep), keep)
        flat = (r * n + i) * n + j
        mask = h.new_zeros(batch, pattern.numel()).index_copy(1, flat, keep)
        kept = adjacency * mask.view(batch, *pattern.shape)
        touched = kept.sum(dim=(1, 3)) + kept.sum(dim=(1, 2))  # in- and out-degree
        node_mask = (touched > 0).to(h.dtype)
        return AbstractedGraph(h, kept, node_mask, frobenius_loss(kept))

    def extra_repr(self) -> str:
        return f"channels={self.out_channels}, tau={self.tau}"


class RGAEAbstractor(nn.Module):
    """Relational graph autoencoder (see the module docstring).

    Args:
        channels: size of the R-GCN node states it encodes.
        num_relations: R, one bilinear decoder matrix each.
        latent: size of the node latents the policy reads.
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
            channels, channels, num_relations, num_layers=2, num_bases=num_bases,
            out_channels=latent, final_activation=False,
        )  # fmt: skip
        self.relation_decoder = nn.Parameter(torch.empty(num_relations, latent, latent))
        self.class_decoder = nn.Linear(latent, num_classes)
        nn.init.xavier_uniform_(self.relation_decoder)

    def decode(self, z: Tensor) -> tuple[Tensor, Tensor]:
        """Adjacency logits (batch, R, N, N) = z_iᵀ D_r z_j and class logits (batch, N, C)."""
        adjacency = (z.unsqueeze(1) @ self.relation_decoder) @ z.unsqueeze(1).transpose(-1, -2)
        return adjacency, self.class_decoder(z)

    def reconstruction_loss(self, z: Tensor, adjacency: Tensor, features: Tensor) -> Tensor:
        """BCE of every off-diagonal adjacency entry plus cross entropy of the node classes."""
        adjacency_logits, class_logits = self.decode(z)
        target = adjacency.expand_as(adjacency_logits)
        off_diagonal = ~torch.eye(z.shape[1], dtype=torch.bool, device=z.device)
        bce = F.binary_cross_entropy_with_logits(
            adjacency_logits[..., off_diagonal], target[..., off_diagonal]
        )
        classes = features[..., : self.num_classes].argmax(-1)
        ce = F.cross_entropy(class_logits.flatten(0, 1), classes.flatten())
        return bce + ce

    def forward(
        self,
        h: Tensor,
        adjacency: Tensor,
        features: Tensor,
        generator: torch.Generator | None = None,
    ) -> AbstractedGraph:
        z = self.encoder(h, adjacency)
        loss = self.reconstruction_loss(z, adjacency, features)
        return AbstractedGraph(z, adjacency, z.new_ones(z.shape[:-1]), loss)


ABSTRACTORS = ("none", "mlp", "rgae")


def make_abstractor(
    name: str, channels: int, num_relations: int, num_classes: int = 5, **options: float
) -> NoAbstractor | MLPAbstractor | RGAEAbstractor:
    """The abstractor called ``name`` (one of ``ABSTRACTORS``); ``options`` go to its class."""
    if name == "none":
        if options:
            raise ValueError(f"abstractor 'none' takes no options, got {sorted(options)}")
        return NoAbstractor(channels)
    if name == "mlp":
        return MLPAbstractor(channels, num_relations, **options)  # type: ignore[arg-type]
    if name == "rgae":
        return RGAEAbstractor(channels, num_relations, num_classes=num_classes, **options)  # type: ignore[arg-type]
    raise ValueError(f"unknown abstractor {name!r}; expected one of {ABSTRACTORS}")
