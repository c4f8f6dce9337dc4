"""The walk cost: stability integral, logistic penalty, bounded fall cost, fall detection."""
from __future__ import annotations

import math

import numpy as np
import pytest

from simreal.workers.gait.cost import (PAPER_PENALTY, FallCost, FallThresholds, Penalty,
                                       StabilityIntegral, trial_cost, walk_stability)


def test_penalty_is_the_papers_logistic():
    x_max = np.array([1.0, 0.4])
    x = np.array([0.5, 0.1])
    expected = 7.5 / (1 + math.exp(-6 * (math.hypot(0.5, 0.1) - 0.75 * math.hypot(1.0, 0.4))))
    assert PAPER_PENALTY(x, x_max) == pytest.approx(expected, rel=1e-12)
    # Half of s exactly at ‖x‖ = λ‖x_max‖; rising; bounded by s.
    at = 0.75 * x_max
    assert PAPER_PENALTY(at, x_max) == pytest.approx(3.75, rel=1e-12)
    vals = [PAPER_PENALTY(t * x_max, x_max) for t in np.linspace(0, 3, 20)]
    assert np.all(np.diff(vals) > 0) and max(vals) < 7.5
    assert Penalty(s=1.0)(np.array([1e6, 0.0]), x_max) == pytest.approx(1.0)
    with pytest.raises(ValueError):
        PAPER_PENALTY(np.ones(3), x_max)


def test_stability_integral_is_the_l1_integral():
    s, s_seconds = StabilityIntegral(0.01), StabilityIntegral(0.01, time_unit=1.0)
    for e in [0.1, -0.2, 0.0, 0.05]:
        s.add(e)
        s_seconds.add(e)
    assert s.value == pytest.approx(0.35)  # rad·cycles: Σ|e_P|
    assert s_seconds.value == pytest.approx(0.01 * 0.35)  # rad·s: Σ|e_P|·dt


def test_fall_cost_is_bounded_and_earlier_falls_cost_more():
    fc = FallCost(offset=2.0, rate=0.15)
    T = 10.0
    assert fc(0.3, 4.0, T) == pytest.approx(2.0 + 0.15 * 6.0 + 0.3)
    assert fc(5.0, 4.0, T) == pytest.approx(2.0 + 0.15 * 6.0 + 0.6)  # the walked part is capped at r·t_f
    costs = [fc(0.1 * t, t, T) for t in np.linspace(0.5, 9.5, 10)]
    assert np.all(np.diff(costs) < 0)
    assert all(2.0 <= c <= fc.bound(T) for c in costs)
    assert fc(0.0, T, T) == pytest.approx(2.0)  # the least a fall can cost is F₀
    # a fall time outside [0, T] (a clock past the sequence's end) is taken at the nearer end: still bounded
    assert fc(0.5, T + 1.0, T) == pytest.approx(fc(0.5, T, T)) and fc(9.0, -1.0, T) == pytest.approx(fc.bound(T))
    assert walk_stability(0.7, False, T, T, fc) == 0.7
    assert walk_stability(0.7, True, 3.0, T, fc) == pytest.approx(fc(0.7, 3.0, T))


def test_fall_thresholds():
    th = FallThresholds(pitch=0.6, roll=0.5, min_trunk_height=0.35)
    assert th.fell(0.1, 0.1, True, 0.5) is None
    assert "pitch" in th.fell(-0.61, 0.0, True, 0.5)
    assert "roll" in th.fell(0.0, 0.51, True, None)
    assert "pitch" in th.fell(0.61, 0.0, True, 0.5) and "roll" in th.fell(0.0, -0.51, True, 0.5)  # both ways
    assert th.fell(-0.59, -0.49, True, 0.36) is None
    assert "height" in th.fell(0.0, 0.0, True, 0.3)
    assert th.fell(0.0, 0.0, True, None) is None  # the real robot has no height
    assert "hemisphere" in th.fell(0.0, 0.0, False, 0.5)


def test_trial_cost_is_mean_plus_penalty():
    x, x_max = np.array([0.2, 0.0]), np.array([1.0, 0.3])
    j, nu = trial_cost([1.0, 2.0, 4.0], x, x_max)
    assert nu == pytest.approx(PAPER_PENALTY(x, x_max))
    assert j == pytest.approx(7.0 / 3.0 + nu)
    with pytest.raises(ValueError):
        trial_cost([], x, x_max)
