"""Feedback filters against their formulas (REFERENCE.md §6)."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simreal.workers.gait.filters import (ExpIntegrator, LineOfBestFitDerivative, MeanFilter,
                                          line_of_best_fit_slope, smooth_deadband)


@pytest.mark.parametrize("x, r, expected", [
    (0.0, 0.1, 0.0), (0.1, 0.1, 0.01 / 0.4), (-0.1, 0.1, -0.025), (0.2, 0.1, 0.1), (0.5, 0.1, 0.4),
    (-0.5, 0.1, -0.4), (0.05, 0.0, 0.05), (-0.03, 0.0, -0.03),
])
def test_smooth_deadband_values(x, r, expected):
    assert smooth_deadband(x, r) == pytest.approx(expected, abs=1e-15)


def test_smooth_deadband_is_c1_at_the_seam_and_odd():
    r = 0.035
    left, right = smooth_deadband(2 * r - 1e-9, r), smooth_deadband(2 * r + 1e-9, r)
    assert left == pytest.approx(r, abs=1e-8) and right == pytest.approx(r, abs=1e-8)
    h = 1e-7
    slope_in = (smooth_deadband(2 * r - h, r) - smooth_deadband(2 * r - 2 * h, r)) / h
    assert slope_in == pytest.approx(1.0, abs=1e-4)
    xs = np.linspace(-0.3, 0.3, 61)
    assert np.allclose(smooth_deadband(xs, r), -smooth_deadband(-xs, r))
    assert np.all(np.diff(smooth_deadband(xs, r)) >= 0)  # monotone
    with pytest.raises(ValueError):
        smooth_deadband(0.1, -1.0)


@settings(max_examples=40, deadline=None)
@given(st.lists(st.floats(-10, 10), min_size=1, max_size=40), st.integers(1, 12))
def test_mean_filter_is_the_mean_of_the_last_n(xs, n):
    f = MeanFilter(n)
    for i, x in enumerate(xs):
        y = f.update(x)
        assert y == pytest.approx(np.mean(xs[max(0, i - n + 1): i + 1]), abs=1e-9)


def test_line_of_best_fit_recovers_a_ramp_and_matches_polyfit():
    dt = 0.01
    t = np.arange(30) * dt
    assert line_of_best_fit_slope(0.3 + 2.5 * t, dt) == pytest.approx(2.5, rel=1e-12)
    rng = np.random.default_rng(0)
    x = rng.normal(size=30)
    w = np.linspace(0.2, 1.0, 30)
    # numpy's weighted polyfit minimizes Σ (w_i r_i)², i.e. weights √w in our Σ w r² form.
    expected = np.polyfit(t, x, 1, w=np.sqrt(w))[0]
    assert line_of_best_fit_slope(x, dt, w) == pytest.approx(expected, rel=1e-9)
    assert line_of_best_fit_slope(x[:1], dt) == 0.0


def test_line_of_best_fit_filter_uses_a_window_of_n():
    dt, n = 0.01, 10
    d = LineOfBestFitDerivative(n, dt)
    xs = np.concatenate([np.zeros(20), np.arange(1, 21) * 0.01])  # a ramp of 1/s starting at sample 20
    out = [d.update(x) for x in xs]
    assert out[19] == 0.0
    assert out[-1] == pytest.approx(1.0, rel=1e-12)  # window fully on the ramp
    assert 0 < out[22] < 1.0  # window straddles the kink
    with pytest.raises(ValueError):
        LineOfBestFitDerivative(5, dt, weights=np.ones(4))


def test_exp_integrator_formula_and_half_life():
    dt, half = 0.01, 0.5
    integ = ExpIntegrator(half, dt)
    assert integ.a == pytest.approx(0.5 ** (0.01 / 0.5))
    xs = np.random.default_rng(1).normal(size=50)
    ref = 0.0
    for x in xs:
        ref = x + integ.a * ref
        assert integ.update(x) == pytest.approx(ref, abs=1e-12)
    # After one half-life without input the integral has halved.
    integ.reset()
    integ.update(1.0)
    for _ in range(int(round(half / dt))):
        v = integ.update(0.0)
    assert v == pytest.approx(0.5, rel=1e-9)
    assert ExpIntegrator(0.0, dt).update(3.0) == 3.0
