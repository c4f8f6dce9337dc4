"""Which 2D slices the posterior figure shows: every parameter in at least one, P with D where they pair."""
from __future__ import annotations

import pytest

from simreal.report.posterior import slice_pairs


@pytest.mark.parametrize("dim", range(2, 9))
def test_every_parameter_is_in_a_slice_and_each_slice_is_two_distinct_ones(dim):
    pairs = slice_pairs(dim)
    assert {k for pair in pairs for k in pair} == set(range(dim))
    assert all(0 <= i < j < dim for i, j in pairs) and len(set(pairs)) == len(pairs)


def test_consecutive_pairs_are_kept_and_a_one_parameter_study_has_no_slice():
    assert slice_pairs(1) == []
    assert slice_pairs(2) == [(0, 1)]
    assert slice_pairs(4) == [(0, 1), (2, 3)]  # (arm P, arm D), (ankle P, ankle D)
    assert slice_pairs(5) == [(0, 1), (2, 3), (3, 4)]
