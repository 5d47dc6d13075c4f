"""The movement rules: every conflict case, and the batch form agreeing with the scalar one."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from mjnav.world.maze import Layout
from mjnav.world.rules import resolve_moves, resolve_moves_batch

UP, DOWN, LEFT, RIGHT = range(4)

OPEN = Layout.from_text(
    """
    #######
    #.....#
    #.....#
    #..G..#
    #.....#
    #0...1#
    #######
    """
)


def step(positions, moves, arrived=None, layout=OPEN, goal=None):
    arrived = arrived or [False] * len(positions)
    goal = goal or layout.goal
    new, coll = resolve_moves(positions, moves, arrived, layout.walls, goal)
    # Every case must come out the same from the batch form.
    bnew, bcoll = resolve_moves_batch(
        np.array([positions]),
        np.array([moves]),
        np.array([arrived]),
        layout.walls[None],
        np.array([goal]),
    )
    assert [tuple(p) for p in bnew[0].tolist()] == new
    assert bcoll[0].tolist() == coll
    return new, coll


def test_free_moves_in_every_direction():
    assert step([(2, 2)], [UP]) == ([(1, 2)], [0])
    assert step([(2, 2)], [DOWN]) == ([(3, 2)], [0])
    assert step([(2, 2)], [LEFT]) == ([(2, 1)], [0])
    assert step([(2, 2)], [RIGHT]) == ([(2, 3)], [0])


def test_move_into_wall_stays_with_one_collision():
    assert step([(1, 1)], [UP]) == ([(1, 1)], [1])
    assert step([(1, 1)], [LEFT]) == ([(1, 1)], [1])


def test_same_target_both_stay():
    assert step([(1, 1), (1, 3)], [RIGHT, LEFT]) == ([(1, 1), (1, 3)], [1, 1])


def test_same_target_on_the_goal_is_allowed():
    # The goal (3, 3) may hold any number of agents.
    assert step([(2, 3), (3, 2)], [DOWN, RIGHT]) == ([(3, 3), (3, 3)], [0, 0])


def test_swap_both_stay():
    assert step([(1, 1), (1, 2)], [RIGHT, LEFT]) == ([(1, 1), (1, 2)], [1, 1])


def test_moving_into_a_vacated_cell_is_allowed():
    assert step([(1, 1), (1, 2)], [RIGHT, RIGHT]) == ([(1, 2), (1, 3)], [0, 0])
    # A chain of three, listed in any order.
    assert step([(1, 3), (1, 1), (1, 2)], [RIGHT, RIGHT, RIGHT]) == (
        [(1, 4), (1, 2), (1, 3)],
        [0, 0, 0],
    )


def test_moving_into_a_cell_whose_holder_stays_is_blocked():
    # Holder bumps into the wall, follower bumps into the holder.
    assert step([(1, 4), (1, 5)], [RIGHT, RIGHT]) == ([(1, 4), (1, 5)], [1, 1])
    # Holder moves elsewhere but is itself blocked by a same-target conflict.
    new, coll = step([(1, 1), (1, 2), (2, 3), (1, 4)], [RIGHT, RIGHT, UP, LEFT])
    assert new == [(1, 1), (1, 2), (2, 3), (1, 4)] and coll == [1, 1, 1, 1]


def test_rotation_of_four_is_blocked():
    positions = [(1, 1), (1, 2), (2, 2), (2, 1)]
    new, coll = step(positions, [RIGHT, DOWN, LEFT, UP])
    assert new == positions and coll == [1, 1, 1, 1]


def test_arrived_agents_are_ignored_and_do_not_block_the_goal():
    new, coll = step([(3, 3), (3, 2)], [LEFT, RIGHT], arrived=[True, False])
    assert new == [(3, 3), (3, 3)] and coll == [0, 0]


@st.composite
def worlds(draw):
    h, w = draw(st.integers(4, 8)), draw(st.integers(4, 8))
    walls = np.ones((h, w), dtype=bool)
    interior = draw(st.lists(st.booleans(), min_size=(h - 2) * (w - 2), max_size=(h - 2) * (w - 2)))
    walls[1:-1, 1:-1] = np.array(interior).reshape(h - 2, w - 2) & draw(st.booleans())
    free = [tuple(c) for c in np.argwhere(~walls)]
    if len(free) < 2:
        free = [(1, 1), (1, 2)]
        walls[1, 1] = walls[1, 2] = False
    n = draw(st.integers(1, min(5, len(free) - 1)))
    picks = draw(st.permutations(range(len(free))))[: n + 1]
    goal, positions = free[picks[0]], [free[p] for p in picks[1:]]
    moves = draw(st.lists(st.integers(0, 3), min_size=n, max_size=n))
    arrived = [False] * n
    return walls, goal, positions, moves, arrived


@given(worlds())
@settings(max_examples=400, deadline=None)
def test_batch_rules_agree_and_keep_the_invariants(world):
    walls, goal, positions, moves, arrived = world
    new, coll = resolve_moves(positions, moves, arrived, walls, goal)
    bnew, bcoll = resolve_moves_batch(
        np.array([positions]), np.array([moves]), np.array([arrived]), walls[None], np.array([goal])
    )
    assert [tuple(p) for p in bnew[0].tolist()] == new
    assert bcoll[0].tolist() == coll
    off_goal = [p for p in new if p != goal]
    assert len(off_goal) == len(set(off_goal)), "two agents share a cell off the goal"
    for old, nxt, c in zip(positions, new, coll, strict=True):
        assert not walls[nxt]
        assert abs(old[0] - nxt[0]) + abs(old[1] - nxt[1]) <= 1
        assert (old == nxt) == bool(c)  # a non-arrived agent stays exactly when it collided
