"""The relational graph of an observation (Table I of the paper).

Every tile of the (view × view) observation is a node. For two different nodes
v_i, v_j with coordinates (x, y) (x growing east, y growing north, tiles of side z),
``A[r, i, j]`` is true exactly when relation r(v_i, v_j) holds by its Table I rule:

==============  ============================================
rightAdj        x_i = x_j + z  and  y_i = y_j
leftAdj         x_i = x_j - z  and  y_i = y_j
topAdj          y_i = y_j + z  and  x_i = x_j
bottomAdj       y_i = y_j - z  and  x_i = x_j
topRightAdj     x_i = x_j + z  and  y_i = y_j + z
topLeftAdj      x_i = x_j - z  and  y_i = y_j + z
bottomRightAdj  x_i = x_j + z  and  y_i = y_j - z
bottomLeftAdj   x_i = x_j - z  and  y_i = y_j - z
right           x_i > x_j
left            x_i < x_j
top             y_i > y_j
bottom          y_i < y_j
aligned         x_i = x_j  or  y_i = y_j
adjacent        |x_i - x_j| ≤ z  and  |y_i - y_j| ≤ z
==============  ============================================

Equalities and inequalities use a tolerance, so the rules work for any object
coordinates (the paper's footnote 3), not only for grid ones.

Relation sets (``RELATION_SETS``) name the subsets of Fig. 4: ``local8`` (the eight
local directional relations), ``remote4`` (the four remote ones, between every two
tiles), ``all14`` (all of Table I) and ``remote4_star``: the remote relations measured
from the agent only, the edges of ``remote4`` with an end at the agent's own node (the
view's centre, node view² // 2), a star around it. In a 7×7 view ``remote4`` has 4,116
edges and ``remote4_star`` 168 (``edge_counts``).

Message-passing convention: ``N_i^r = {j : A[r, i, j]}`` is the set node i aggregates
from under relation r; in PyTorch Geometric's edge-list form that is an edge j → i,
so ``edge_index = [[j, ...], [i, ...]]`` (source row first) with ``edge_type = r``.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import cache

import numpy as np

from mjnav.world.tiles import N_TILE_CLASSES

RELATIONS: tuple[str, ...] = (
    "rightAdj",
    "leftAdj",
    "topAdj",
    "bottomAdj",
    "topRightAdj",
    "topLeftAdj",
    "bottomRightAdj",
    "bottomLeftAdj",
    "right",
    "left",
    "top",
    "bottom",
    "aligned",
    "adjacent",
)

#: Named relation subsets used by the paper's experiments (Fig. 4): the relations of
#: each, in the order of the adjacency's first axis.
RELATION_SETS: dict[str, tuple[str, ...]] = {
    "local8": RELATIONS[:8],
    "remote4": RELATIONS[8:12],
    "all14": RELATIONS,
    "remote4_star": RELATIONS[8:12],
}

#: Relation sets whose edges all have an end at the agent's own node (a star around it):
#: their relations' edges between two other nodes are left out.
STAR_SETS: frozenset[str] = frozenset({"remote4_star"})


def resolve_relations(relations: str | Sequence[str]) -> tuple[str, ...]:
    """The relation names of a set (``local8``, ``remote4``, ``all14``, ``remote4_star``)
    or of a list of names."""
    if isinstance(relations, str):
        if relations not in RELATION_SETS:
            raise ValueError(
                f"unknown relation set {relations!r}; expected one of {sorted(RELATION_SETS)}"
            )
        return RELATION_SETS[relations]
    names = tuple(relations)
    unknown = [r for r in names if r not in RELATIONS]
    if unknown or not names:
        raise ValueError(f"unknown relations {unknown or names}; expected names from {RELATIONS}")
    if len(set(names)) != len(names):
        raise ValueError(f"relations repeat a name: {names}")
    return names


def is_star(relations: str | Sequence[str]) -> bool:
    """Whether ``relations`` names a star set (``STAR_SETS``): edges only at the agent's node."""
    return isinstance(relations, str) and relations in STAR_SETS


def relation_tensor(
    coords: np.ndarray,
    z: float,
    relations: str | Sequence[str] = RELATIONS,
    atol: float | None = None,
    centre: int | None = None,
) -> np.ndarray:
    """Adjacency of every relation: bool (R, N, N), ``A[r, i, j]`` = r(v_i, v_j), i ≠ j.

    Args:
        coords: (N, 2) node coordinates (x, y), x east, y north.
        z: tile side, in the units of ``coords``.
        relations: names in the order of the output's first axis, or a set name.
        atol: tolerance of equalities and strict inequalities; default ``1e-6 * z``.
        centre: keep only the edges with an end at this node (a star around it); a star
            set (``remote4_star``) needs it, the agent's node.
    """
    names = resolve_relations(relations)
    if is_star(relations) and centre is None:
        raise ValueError(
            f"relation set {relations!r} is a star around the agent's node: pass its index "
            "as centre"
        )
    coords = np.asarray(coords, dtype=np.float64)
    if coords.ndim != 2 or coords.shape[1] != 2:
        raise ValueError(f"coords must have shape (N, 2), got {coords.shape}")
    if not z > 0:
        raise ValueError(f"tile side z must be positive, got {z}")
    tol = 1e-6 * z if atol is None else atol
    dx = coords[:, None, 0] - coords[None, :, 0]  # x_i - x_j
    dy = coords[:, None, 1] - coords[None, :, 1]

    def eq(a: np.ndarray, b: float) -> np.ndarray:
        return np.abs(a - b) <= tol

    rules = {
        "rightAdj": lambda: eq(dx, z) & eq(dy, 0),
        "leftAdj": lambda: eq(dx, -z) & eq(dy, 0),
        "topAdj": lambda: eq(dy, z) & eq(dx, 0),
        "bottomAdj": lambda: eq(dy, -z) & eq(dx, 0),
        "topRightAdj": lambda: eq(dx, z) & eq(dy, z),
        "topLeftAdj": lambda: eq(dx, -z) & eq(dy, z),
        "bottomRightAdj": lambda: eq(dx, z) & eq(dy, -z),
        "bottomLeftAdj": lambda: eq(dx, -z) & eq(dy, -z),
        "right": lambda: dx > tol,
        "left": lambda: dx < -tol,
        "top": lambda: dy > tol,
        "bottom": lambda: dy < -tol,
        "aligned": lambda: eq(dx, 0) | eq(dy, 0),
        "adjacent": lambda: (np.abs(dx) <= z + tol) & (np.abs(dy) <= z + tol),
    }
    adjacency = np.stack([rules[name]() for name in names])
    n = coords.shape[0]
    adjacency[:, np.arange(n), np.arange(n)] = False
    if centre is not None:
        if not 0 <= centre < n:
            raise ValueError(f"centre={centre} is not a node: expected 0..{n - 1}")
        star = np.zeros((n, n), dtype=bool)
        star[centre, :] = star[:, centre] = True
        adjacency &= star
    return adjacency


def view_coords(view: int) -> np.ndarray:
    """(view², 2) coordinates (x, y) of the tiles of a view, node k = row * view + col.

    x = col and y = view - 1 - row (row 0 is the view's northern edge), in tile units.
    """
    rows, cols = np.divmod(np.arange(view * view), view)
    return np.stack([cols, view - 1 - rows], axis=1).astype(np.float64)


def agent_node(view: int) -> int:
    """Index of the agent's own node, the view's centre tile (view² // 2)."""
    return view * view // 2


@cache
def _view_adjacency(view: int, names: tuple[str, ...], centre: int | None) -> np.ndarray:
    adjacency = relation_tensor(view_coords(view), 1.0, names, centre=centre)
    adjacency.setflags(write=False)
    return adjacency


def view_adjacency(view: int, relations: str | Sequence[str] = RELATIONS) -> np.ndarray:
    """bool (R, view², view²): the relation tensor of a view's tiles (the same for every
    view); a star set keeps the edges at the agent's node (``agent_node``)."""
    centre = agent_node(view) if is_star(relations) else None
    return _view_adjacency(view, resolve_relations(relations), centre)


@dataclass(frozen=True)
class EdgeCounts:
    """The size of a view's graph under one relation set (``edge_counts``)."""

    relations: tuple[str, ...]
    per_relation: tuple[int, ...]
    """Edges |E_r| of each relation, in the order of ``relations``."""
    agent_edges: int
    """Edges with an end at the agent's node: the MLP abstractor keeps them without
    scoring them (``learners.networks.abstractors``)."""

    @property
    def total(self) -> int:
        """Edges a view, all relations."""
        return sum(self.per_relation)

    @property
    def scored_edges(self) -> int:
        """Edges between two other nodes: those the MLP abstractor keeps or drops."""
        return self.total - self.agent_edges

    @property
    def loss_scale(self) -> float:
        """Σ_r √|E_r|: the abstraction loss Σ_r ‖A_r‖_F of the graph with every edge kept."""
        return sum(math.sqrt(e) for e in self.per_relation)


def edge_counts(view: int, relations: str | Sequence[str]) -> EdgeCounts:
    """Edge counts of a (view × view) view's graph under ``relations`` (a set name or names)."""
    adjacency = view_adjacency(view, relations)
    centre = agent_node(view)
    at_agent = adjacency[:, centre, :].sum() + adjacency[:, :, centre].sum()
    return EdgeCounts(
        resolve_relations(relations),
        tuple(int(e) for e in adjacency.sum((1, 2))),
        int(at_agent),  # no self-loops: no edge has the agent at both ends
    )


def node_features(tiles: np.ndarray) -> np.ndarray:
    """float32 (..., view², N_TILE_CLASSES + 2): one-hot tile class and the position in the view.

    The position is (x, y) scaled to [-1, 1], x east and y north, the agent at (0, 0).
    ``tiles`` is int (..., view, view); leading axes are kept (batching).
    """
    tiles = np.asarray(tiles)
    view = tiles.shape[-1]
    if tiles.shape[-2] != view:
        raise ValueError(f"tiles must be square (..., view, view), got {tiles.shape}")
    flat = tiles.reshape(*tiles.shape[:-2], view * view).astype(np.int64)
    if flat.size and (flat.min() < 0 or flat.max() >= N_TILE_CLASSES):
        raise ValueError(f"tile classes must lie in 0..{N_TILE_CLASSES - 1}")
    onehot = np.eye(N_TILE_CLASSES, dtype=np.float32)[flat]
    half = view // 2
    pos = ((view_coords(view) - half) / max(half, 1)).astype(np.float32)
    pos = np.broadcast_to(pos, (*flat.shape, 2))
    return np.concatenate([onehot, pos], axis=-1)


def observation_graph(
    tiles: np.ndarray, relations: str | Sequence[str] = RELATIONS
) -> tuple[np.ndarray, np.ndarray]:
    """Node features (B, N, F) and adjacency (B, R, N, N) for a batch of tiles (B, view, view)."""
    tiles = np.asarray(tiles)
    if tiles.ndim == 2:
        tiles = tiles[None]
    adjacency = view_adjacency(tiles.shape[-1], relations)
    batch = np.broadcast_to(adjacency, (tiles.shape[0], *adjacency.shape))
    return node_features(tiles), batch


def edge_list(adjacency: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The PyTorch Geometric form of (R, N, N) or batched (B, R, N, N) adjacency.

    Returns ``edge_index`` int64 (2, E) with sources (j) in row 0 and targets (i) in
    row 1, and ``edge_type`` int64 (E,). A batch is flattened into one disjoint graph
    with node ids offset by ``b * N``, as PyG batches graphs.
    """
    adjacency = np.asarray(adjacency, dtype=bool)
    if adjacency.ndim == 3:
        adjacency = adjacency[None]
    if adjacency.ndim != 4 or adjacency.shape[-1] != adjacency.shape[-2]:
        raise ValueError(f"adjacency must be (R, N, N) or (B, R, N, N), got {adjacency.shape}")
    n = adjacency.shape[-1]
    b, r, i, j = np.nonzero(adjacency)
    edge_index = np.stack([b * n + j, b * n + i]).astype(np.int64)
    return edge_index, r.astype(np.int64)
