"""The feedback pipeline and the gain matrix against their formulas (REFERENCE.md §6)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from simreal.workers.gait.actions import CorrectiveActions
from simreal.workers.gait.feedback import (E_INDEX, FeedbackConfig, FeedbackPipeline, GainMatrix,
                                           PlaneConfig, PlaneFeedback)
from simreal.workers.gait.filters import smooth_deadband

DT = 0.01


def test_expected_angle_follows_the_phase():
    cfg = PlaneConfig(expected_offset=0.05, expected_mag=0.02, expected_phase=0.5)
    assert cfg.expected(0.5) == pytest.approx(0.05)
    assert cfg.expected(0.5 + math.pi / 2) == pytest.approx(0.07)
    # A fused angle that tracks the expected angle exactly has no deviation and no feedback.
    plane = PlaneFeedback(cfg, DT)
    for n in range(100):
        phase = (n * 0.2) % (2 * math.pi) - math.pi
        dev, e_p, e_i, e_d = plane.update(cfg.expected(phase), phase)
        assert abs(dev) < 1e-15 and abs(e_p) < 1e-15 and abs(e_i) < 1e-15 and abs(e_d) < 1e-12


def test_p_term_is_deadbanded_mean_of_the_deviation():
    cfg = PlaneConfig(expected_offset=0.02, mean_n=4, deadband_p=0.01)
    plane = PlaneFeedback(cfg, DT)
    xs = [0.0, 0.05, 0.08, 0.1, 0.1, 0.03]
    devs = []
    for x in xs:
        dev, e_p, _, _ = plane.update(x, 0.0)
        devs.append(x - 0.02)
        assert dev == pytest.approx(x - 0.02)
        assert e_p == pytest.approx(smooth_deadband(np.mean(devs[-4:]), 0.01), abs=1e-15)


def test_d_term_from_filtered_and_raw_signal():
    # A ramp of 0.5 rad/s: both sources see slope 0.5 once their windows are full.
    for filtered in (True, False):
        plane = PlaneFeedback(PlaneConfig(mean_n=5, d_n=10, d_from_filtered=filtered), DT)
        for n in range(40):
            _, _, _, e_d = plane.update(0.5 * n * DT, 0.0)
        assert e_d == pytest.approx(0.5, rel=1e-9)
    # On alternating noise the filtered source gives a far smaller derivative than the raw one.
    noise = [0.01 * (-1) ** n for n in range(60)]
    out = {}
    for filtered in (True, False):
        plane = PlaneFeedback(PlaneConfig(mean_n=4, d_n=5, d_from_filtered=filtered), DT)
        e_d = [plane.update(x, 0.0)[3] for x in noise]
        out[filtered] = max(abs(v) for v in e_d[10:])  # after the windows have filled
    assert out[True] < 0.2 * out[False]


def test_i_term_is_the_mean_filtered_exponential_integral():
    cfg = PlaneConfig(i_half_life=0.1, i_mean_n=3)
    plane = PlaneFeedback(cfg, DT)
    a = 0.5 ** (DT / 0.1)
    integral, hist = 0.0, []
    for x in [0.1, 0.2, -0.1, 0.0, 0.3]:
        integral = x + a * integral
        hist.append(integral)
        assert plane.update(x, 0.0)[2] == pytest.approx(np.mean(hist[-3:]), abs=1e-15)


def test_pipeline_vector_order_and_gain_matrix():
    pipe = FeedbackPipeline(FeedbackConfig(roll=PlaneConfig(mean_n=1), pitch=PlaneConfig(mean_n=1)), DT)
    out = pipe.update(fused_pitch=0.1, fused_roll=-0.2, phase=0.0)
    assert out.e[E_INDEX["pitch.p"]] == pytest.approx(0.1) and out.e[E_INDEX["roll.p"]] == pytest.approx(-0.2)
    assert out.dev_pitch == pytest.approx(0.1) and out.dev_roll == pytest.approx(-0.2)
    k = GainMatrix({("ankle_y", "pitch.p"): 0.5, ("ankle_y", "pitch.d"): 0.1, ("hip_x", "roll.p"): 0.3,
                    ("arm_y", "pitch.p"): -2.0}, bias={"com_x": 0.004})
    e = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    u = k.actions(e)
    assert isinstance(u, CorrectiveActions)
    assert u.ankle_y == pytest.approx(0.5 * 4 + 0.1 * 6)
    assert u.hip_x == pytest.approx(0.3) and u.arm_y == pytest.approx(-8.0)
    assert u.com_x == pytest.approx(0.004) and u.ankle_x == 0.0 and u.support_foot_y == 0.0
    assert k.K.shape == (10, 6)


def test_gain_matrix_rejects_unknown_names():
    with pytest.raises(ValueError, match="unknown corrective action 'ankle'"):
        GainMatrix({("ankle", "pitch.p"): 1.0})
    with pytest.raises(ValueError, match="unknown PID term 'pitch.x'"):
        GainMatrix({("ankle_y", "pitch.x"): 1.0})
