"""Lockstep against the grid backend: same layouts and moves, same cells; and perception.

Slow (about a minute on one core): 20 layouts × 100 steps at each density.
"""

import pytest

from tests.physics.lockstep import run_lockstep


@pytest.mark.slow
@pytest.mark.parametrize("density", [0.15, 0.25])
def test_same_cells_as_grid_and_tiles_as_ground_truth(density):
    stats = run_lockstep(20, density, steps=100)
    assert stats.steps >= 2000
    assert stats.agreement >= 0.995, stats.mismatches[:5]
    assert stats.perception >= 0.999
