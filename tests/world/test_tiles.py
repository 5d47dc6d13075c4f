"""The tile view: a robot that does not see the goal reads its cell as floor, or as the
robot waiting on it."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mjnav.world.maze import Layout, generate_layout
from mjnav.world.tiles import Tile, observe_tiles, observe_tiles_batch, static_map

ROOM = Layout.from_text(
    """
    #######
    #..G..#
    #0...1#
    #######
    """
)


@settings(max_examples=50, deadline=None)
@given(st.integers(0, 2**31), st.sampled_from([3, 5, 7]))
def test_the_goal_less_map_differs_only_at_the_goal(seed, view):
    layout = generate_layout((9, 9), 0.2, 2, np.random.default_rng(seed))
    shown, hidden = static_map(layout, view), static_map(layout, view, show_goal=False)
    pad = view // 2
    goal = (layout.goal[0] + pad, layout.goal[1] + pad)
    assert shown[goal] == Tile.GOAL and hidden[goal] == Tile.FLOOR
    assert np.argwhere(shown != hidden).tolist() == [list(goal)]
    assert not (hidden == Tile.GOAL).any()


def test_a_robot_waiting_on_a_hidden_goal_reads_as_a_robot():
    positions = [ROOM.goal, ROOM.starts[1]]
    shown, hidden = static_map(ROOM, 5), static_map(ROOM, 5, show_goal=False)
    # Robot 1 at (2, 5) sees the goal (1, 3) at view cell (1, 0).
    assert observe_tiles(shown, positions, 1, 5)[1, 0] == Tile.GOAL
    assert observe_tiles(hidden, positions, 1, 5)[1, 0] == Tile.AGENT
    assert observe_tiles(hidden, [ROOM.starts[0], ROOM.starts[1]], 1, 5)[1, 0] == Tile.FLOOR
    batch = observe_tiles_batch(hidden[None], np.array([positions]), 5)
    assert np.array_equal(batch[0, 1], observe_tiles(hidden, positions, 1, 5))
