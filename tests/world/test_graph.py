"""Table I relations against their rules, named subsets, view graphs and the edge list."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from mjnav.world.graph import (
    RELATION_SETS,
    RELATIONS,
    agent_node,
    edge_counts,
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
    assert RELATION_SETS["remote4_star"] == ("right", "left", "top", "bottom")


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


# The 3×3 star written out by hand: nodes 0..8 row by row from the north-west, the agent
# node 4 at (x, y) = (1, 1); column x = 0 is nodes 0, 3, 6, column 2 nodes 2, 5, 8, row
# y = 2 (north) nodes 0, 1, 2, row 0 nodes 6, 7, 8. A[r, i, j] = r(v_i, v_j).
STAR_3X3 = {
    "right": {(2, 4), (5, 4), (8, 4), (4, 0), (4, 3), (4, 6)},  # x_i > x_j
    "left": {(0, 4), (3, 4), (6, 4), (4, 2), (4, 5), (4, 8)},  # x_i < x_j
    "top": {(0, 4), (1, 4), (2, 4), (4, 6), (4, 7), (4, 8)},  # y_i > y_j
    "bottom": {(6, 4), (7, 4), (8, 4), (4, 0), (4, 1), (4, 2)},  # y_i < y_j
}


def test_the_3x3_star_is_the_hand_written_one():
    star = view_adjacency(3, "remote4_star")
    assert agent_node(3) == 4 and star.shape == (4, 9, 9)
    for r, name in enumerate(RELATION_SETS["remote4_star"]):
        edges = {(int(i), int(j)) for i, j in zip(*np.nonzero(star[r]), strict=True)}
        assert edges == STAR_3X3[name], name


@pytest.mark.parametrize(("view", "per_relation"), [(3, 6), (5, 20), (7, 42)])
def test_the_star_is_remote4_at_the_agent_node(view, per_relation):
    star, remote = view_adjacency(view, "remote4_star"), view_adjacency(view, "remote4")
    centre = agent_node(view)
    r, i, j = np.nonzero(star)
    assert ((i == centre) | (j == centre)).all()  # every edge touches the agent's node
    assert remote[r, i, j].all()  # each in the relation remote4 gives that pair
    keep = np.zeros(remote.shape[1:], dtype=bool)
    keep[centre, :] = keep[:, centre] = True
    assert np.array_equal(star, remote & keep)  # and every remote4 edge at the agent
    assert star.sum((1, 2)).tolist() == [per_relation] * 4
    assert star.sum() == 4 * per_relation  # 168 in a 7×7 view


def test_edge_counts_against_hand_counts():
    # 3×3: a local axis relation links 2 pairs in each of 3 rows (6), a diagonal one 2×2
    # pairs (4); a remote one 3 ordered column pairs × 3 × 3 rows (27); aligned: each
    # node's 4 others in its row and column (36); adjacent: each node's neighbours, 8 at
    # the centre, 5 at the 4 edge middles, 3 at the 4 corners (40).
    local = edge_counts(3, "local8")
    assert local.per_relation == (6, 6, 6, 6, 4, 4, 4, 4) and local.total == 40
    assert local.agent_edges == 16 and local.scored_edges == 24  # 8 neighbours, both ways
    assert local.loss_scale == pytest.approx(4 * 6**0.5 + 4 * 2.0)
    remote = edge_counts(3, "remote4")
    assert remote.per_relation == (27,) * 4 and remote.agent_edges == 24  # 6 + 6 nodes, ×2
    assert remote.loss_scale == pytest.approx(4 * 27**0.5)
    everything = edge_counts(3, "all14")
    assert everything.per_relation[12:] == (36, 40) and everything.total == 224
    assert everything.agent_edges == 16 + 24 + 8 + 16  # local, remote, aligned, adjacent
    star = edge_counts(3, "remote4_star")
    assert star.total == star.agent_edges == 24 and star.scored_edges == 0
    # 7×7: the sizes of Fig. 4's sets
    counts = {name: edge_counts(7, name) for name in ("local8", "remote4", "all14", "remote4_star")}
    assert {n: c.total for n, c in counts.items()} == {
        "local8": 312,
        "remote4": 4116,
        "all14": 5328,
        "remote4_star": 168,
    }
    assert {n: c.agent_edges for n, c in counts.items()} == {
        "local8": 16,
        "remote4": 168,
        "all14": 224,
        "remote4_star": 168,
    }
    assert counts["remote4"].per_relation == (1029,) * 4
    assert counts["local8"].loss_scale == pytest.approx(4 * 42**0.5 + 24.0)
    assert counts["remote4_star"].loss_scale == pytest.approx(4 * 42**0.5)


def test_a_star_needs_its_centre():
    coords = view_coords(3)
    with pytest.raises(ValueError, match="star around the agent's node"):
        relation_tensor(coords, 1.0, "remote4_star")
    with pytest.raises(ValueError, match="centre=9 is not a node"):
        relation_tensor(coords, 1.0, "remote4", centre=9)
    assert np.array_equal(
        relation_tensor(coords, 1.0, "remote4_star", centre=4), view_adjacency(3, "remote4_star")
    )
    with pytest.raises(ValueError, match="expected one of .*'remote4_star'"):
        view_adjacency(3, "remote_star")
