"""The colour scale of the cost maps (posterior, grids): the basin where the answer lies must not be one colour."""
from __future__ import annotations

import numpy as np
import pytest

from simreal.report.figure_io import cost_levels


@pytest.mark.parametrize("fall_share", [0.0, 0.1, 0.3])
def test_the_mean_scale_ends_below_the_falls_and_shows_the_walks(fall_share):
    rng = np.random.default_rng(0)
    n_falls = int(1000 * fall_share)
    walks = rng.uniform(20.0, 40.0, size=1000 - n_falls)  # where the gains walk
    falls = np.full(n_falls, 100.0)  # the part of the plane predicted to fall
    levels = cost_levels(np.concatenate([walks, falls]))
    assert levels[0] == walks.min()
    assert 39.0 < levels[-1] < 90.0  # the walks' range and above, not the falls' 100
    assert np.sum(levels < 40.0) >= 7  # a third of the colours or more inside the walks' 20–40


def test_a_flat_mean_still_gives_increasing_levels():
    levels = cost_levels(np.full(50, 30.0))
    assert np.all(np.diff(levels) > 0) and levels[0] == 30.0
