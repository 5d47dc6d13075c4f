"""Wall box merging: an exact, disjoint cover of the wall cells (a round-trip property)."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mjnav.physics.boxes import merge_wall_boxes, paint_boxes
from mjnav.world.maze import generate_layout


@settings(max_examples=300, deadline=None)
@given(
    h=st.integers(1, 12),
    w=st.integers(1, 12),
    seed=st.integers(0, 2**31 - 1),
    p=st.floats(0.0, 1.0),
)
def test_boxes_cover_walls_exactly_once(h, w, seed, p):
    walls = np.random.default_rng(seed).random((h, w)) < p
    boxes = merge_wall_boxes(walls)
    count = paint_boxes(boxes, walls.shape)
    assert np.array_equal(count, walls.astype(np.int32))
    assert len(boxes) <= int(walls.sum())


def test_mazes_merge_into_far_fewer_boxes():
    rng = np.random.default_rng(0)
    for _ in range(50):
        layout = generate_layout((15, 15), 0.25, 2, rng)
        boxes = merge_wall_boxes(layout.walls)
        assert np.array_equal(paint_boxes(boxes, layout.shape), layout.walls.astype(np.int32))
        assert len(boxes) < 0.6 * layout.walls.sum()


def test_border_is_four_boxes():
    walls = np.ones((9, 7), dtype=bool)
    walls[1:-1, 1:-1] = False
    assert len(merge_wall_boxes(walls)) == 4
