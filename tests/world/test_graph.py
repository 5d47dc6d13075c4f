"""Table I relations against their rules, named subsets, view graphs and the edge list."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjnav.world.graph import (
    RELATION_SETS,
    RELATIONS,
    edge_list,
    node_features,
    observation_graph,
    relation_tensor,
    view_adjacency,
    view_coords,
)
from mjnav.world.tiles import N_TILE_CLASSES

# Table I, written out independently of the implementation, per pair of nodes.
RULES = {
    "rightAdj": lambda xi, yi, xj, yj, z: xi == xj + z and yi == yj,
    "leftAdj": lambda xi, yi, xj, yj, z: xi == xj - z and yi == yj,
    "topAdj": lambda xi, yi, xj, yj, z: yi == yj + z and xi == xj,
    "bottomAdj": lambda xi, yi, xj, yj, z: yi == yj - z and xi == xj,
    "topRightAdj": lambda xi, yi, xj, yj, z: xi == xj + z and yi == yj + z,
    "topLeftAdj": lambda xi, yi, xj, yj, z: xi == xj - z and yi == yj + z,
    "bottomRightAdj": lambda xi, yi, xj, yj, z: xi == xj + z and yi == yj - z,
    "bottomLeftAdj": lambda xi, yi, xj, yj, z: xi == xj - z and yi == yj - z,
    "right": lambda xi, yi, xj, yj, z: xi > xj,
    "left": lambda xi, yi, xj, yj, z: xi < xj,
    "top": lambda xi, yi, xj, yj, z: yi > yj,
    "bottom": lambda xi, yi, xj, yj, z: yi < yj,
    "aligned": lambda xi, yi, xj, yj, z: xi == xj or yi == yj,
    "adjacent": lambda xi, yi, xj, yj, z: abs(xi - xj) <= z and abs(yi - yj) <= z,
}


def test_relations_are_table_one_in_order():
    assert tuple(RULES) == RELATIONS and len(RELATIONS) == 14
    assert RELATION_SETS["local8"] == RELATIONS[:8]
    assert RELATION_SETS["remote4"] == ("right", "left", "top", "bottom")
    assert RELATION_SETS["all14"] == RELATIONS


@given(
    cells=st.lists(st.tuples(st.integers(-4, 4), st.integers(-4, 4)), min_size=1, max_size=25),
    z=st.sampled_from([1.0, 0.5, 2.0, 0.1]),
)
@settings(max_examples=200, deadline=None)
def test_every_relation_matches_its_rule(cells, z):
    # Integer multiples of z, so exact rules and the tolerant implementation must agree.
    coords = np.array(cells, dtype=np.float64) * z
    adjacency = relation_tensor(coords, z)
    assert adjacency.shape == (14, len(cells), len(cells)) and adjacency.dtype == bool
    ints = [(x, y) for x, y in cells]
    for r, name in enumerate(RELATIONS):
        for i, (xi, yi) in enumerate(ints):
            for j, (xj, yj) in enumerate(ints):
                expected = i != j and RULES[name](xi, yi, xj, yj, 1)
                assert adjacency[r, i, j] == expected, (name, ints[i], ints[j])


@given(
    coords=st.lists(
        st.tuples(st.floats(-5, 5, allow_nan=False), st.floats(-5, 5, allow_nan=False)),
        min_size=2,
        max_size=12,
    )
)
@settings(max_examples=100, deadline=None)
def test_free_coordinates_keep_the_strict_relations_consistent(coords):
    coords = np.array(coords)
    a = relation_tensor(coords, 1.0)
    idx = {name: k for k, name in enumerate(RELATIONS)}
    # right/left and top/bottom are each other's transpose; adjacency is symmetric.
    assert np.array_equal(a[idx["right"]], a[idx["left"]].T)
    assert np.array_equal(a[idx["top"]], a[idx["bottom"]].T)
    assert np.array_equal(a[idx["adjacent"]], a[idx["adjacent"]].T)
    assert np.array_equal(a[idx["rightAdj"]], a[idx["leftAdj"]].T)
    for r in range(8):  # every local relation implies adjacency
        assert not (a[r] & ~a[idx["adjacent"]]).any()


def test_tolerance_absorbs_float_noise():
    coords = np.array([[0.0, 0.0], [0.5 + 1e-9, 1e-9]])
    a = relation_tensor(coords, 0.5, ["rightAdj", "leftAdj", "aligned"])
    assert a[1, 0, 1] and a[0, 1, 0] and a[2, 0, 1]


def test_subsets_and_errors():
    coords = view_coords(3)
    assert relation_tensor(coords, 1.0, "remote4").shape == (4, 9, 9)
    with pytest.raises(ValueError, match="unknown relation set 'local4'"):
        relation_tensor(coords, 1.0, "local4")
    with pytest.raises(ValueError, match="unknown relations"):
        relation_tensor(coords, 1.0, ["north"])
    with pytest.raises(ValueError, match="shape"):
        relation_tensor(np.zeros((3, 3)), 1.0)


def test_view_graph_layout_and_features():
    coords = view_coords(7)
    assert coords[0].tolist() == [0, 6] and coords[48].tolist() == [6, 0]  # NW and SE corners
    a = view_adjacency(7)
    centre = 24
    rightadj = RELATIONS.index("rightAdj")
    # rightAdj(v_i, v_j): i is one tile east of j: the tile east of the centre is node 25.
    assert a[rightadj, 25, centre] and not a[rightadj, centre, 25]
    assert a[RELATIONS.index("adjacent"), centre].sum() == 8
    tiles = np.random.default_rng(0).integers(0, N_TILE_CLASSES, (4, 7, 7))
    feats, batch = observation_graph(tiles)
    assert feats.shape == (4, 49, N_TILE_CLASSES + 2) and batch.shape == (4, 14, 49, 49)
    assert np.array_equal(feats[..., :N_TILE_CLASSES].argmax(-1), tiles.reshape(4, 49))
    assert feats[0, centre, N_TILE_CLASSES:].tolist() == [0.0, 0.0]
    assert feats[0, 0, N_TILE_CLASSES:].tolist() == [-1.0, 1.0]
    with pytest.raises(ValueError, match="tile classes"):
        node_features(np.full((7, 7), 9))


def test_edge_list_matches_dense_adjacency():
    a = view_adjacency(5, "local8")
    batch = np.stack([a, a])
    edge_index, edge_type = edge_list(batch)
    assert edge_index.shape == (2, 2 * a.sum()) and edge_type.shape == (2 * a.sum(),)
    dense = np.zeros((2 * 25, 8, 2 * 25), dtype=bool)
    dense[edge_index[1], edge_type, edge_index[0]] = True  # target i, relation r, source j
    for b in range(2):
        block = dense[b * 25 : (b + 1) * 25, :, b * 25 : (b + 1) * 25]
        assert np.array_equal(block.transpose(1, 0, 2), a)
