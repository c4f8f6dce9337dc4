"""Fused angles against rotations computed by hand (REFERENCE.md §5)."""
from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simreal.workers.gait.fused import fused_angles, xyzw_to_wxyz


def axis_angle(axis: tuple[float, float, float], angle: float) -> np.ndarray:
    a = np.asarray(axis, float) / np.linalg.norm(axis)
    return np.concatenate([[math.cos(angle / 2)], math.sin(angle / 2) * a])


def qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    w1, x1, y1, z1 = p
    w2, x2, y2, z2 = q
    return np.array([w1 * w2 - x1 * x2 - y1 * y2 - z1 * z2, w1 * x2 + x1 * w2 + y1 * z2 - z1 * y2,
                     w1 * y2 - x1 * z2 + y1 * w2 + z1 * x2, w1 * z2 + x1 * y2 - y1 * x2 + z1 * w2])


def rotation_matrix(q: np.ndarray) -> np.ndarray:
    w, x, y, z = q / np.linalg.norm(q)
    return np.array([[1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
                     [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
                     [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)]])


def test_identity_is_upright_zero():
    f = fused_angles(np.array([1.0, 0, 0, 0]))
    assert (f.pitch, f.roll, f.yaw, f.hemisphere) == (0.0, 0.0, 0.0, True)


@pytest.mark.parametrize("angle", [-1.2, -0.3, 0.1, 0.7, 1.5])
def test_pure_pitch_and_pure_roll(angle):
    f = fused_angles(axis_angle((0, 1, 0), angle))
    assert f.pitch == pytest.approx(angle, abs=1e-12) and f.roll == pytest.approx(0.0, abs=1e-12)
    f = fused_angles(axis_angle((1, 0, 0), angle))
    assert f.roll == pytest.approx(angle, abs=1e-12) and f.pitch == pytest.approx(0.0, abs=1e-12)


@pytest.mark.parametrize("yaw", [-3.0, -1.0, 0.5, 2.0, 3.1])
def test_pure_yaw_wraps_into_half_open_interval(yaw):
    f = fused_angles(axis_angle((0, 0, 1), yaw))
    assert f.yaw == pytest.approx(yaw, abs=1e-12)
    assert f.pitch == pytest.approx(0.0, abs=1e-12) and f.roll == pytest.approx(0.0, abs=1e-12)
    # q and −q are the same rotation: the yaw must agree after wrapping.
    assert fused_angles(-axis_angle((0, 0, 1), yaw)).yaw == pytest.approx(yaw, abs=1e-12)


def test_yaw_does_not_change_tilt():
    tilt = qmul(axis_angle((0, 1, 0), 0.3), axis_angle((1, 0, 0), 0.2))
    f0 = fused_angles(tilt)
    f1 = fused_angles(qmul(axis_angle((0, 0, 1), 1.1), tilt))  # yaw in the world frame first
    assert f1.pitch == pytest.approx(f0.pitch, abs=1e-12) and f1.roll == pytest.approx(f0.roll, abs=1e-12)


def test_combined_tilt_hand_computed():
    # Pitch 0.4 about y, then roll 0.3 about the new x (ZYX Euler with yaw 0): the body y axis
    # R[:,1] = (sin r sin p, cos r, sin r cos p), so fused roll = asin(sin 0.3 cos 0.4) ≠ 0.3 (Euler roll),
    # and fused pitch = Euler pitch = 0.4.
    q = qmul(axis_angle((0, 1, 0), 0.4), axis_angle((1, 0, 0), 0.3))
    f = fused_angles(q)
    assert f.pitch == pytest.approx(0.4, abs=1e-12)
    assert f.roll == pytest.approx(math.asin(math.sin(0.3) * math.cos(0.4)), abs=1e-12)
    assert abs(f.roll - 0.3) > 0.01


def test_hemisphere_flips_upside_down():
    assert fused_angles(axis_angle((0, 1, 0), 1.4)).hemisphere
    assert not fused_angles(axis_angle((0, 1, 0), 1.8)).hemisphere
    upside_down = fused_angles(axis_angle((1, 0, 0), math.pi))
    assert not upside_down.hemisphere
    # Pitched past 90°: fused pitch folds back (asin range) and only the hemisphere tells them apart.
    a, b = fused_angles(axis_angle((0, 1, 0), 1.2)), fused_angles(axis_angle((0, 1, 0), math.pi - 1.2))
    assert a.pitch == pytest.approx(b.pitch, abs=1e-12) and a.hemisphere != b.hemisphere


@settings(max_examples=60, deadline=None)
@given(st.lists(st.floats(-1, 1), min_size=4, max_size=4).filter(lambda v: np.linalg.norm(v) > 0.1))
def test_matches_rotation_matrix_entries(v):
    q = np.array(v)
    r = rotation_matrix(q)
    f = fused_angles(q)
    # Compare sines: asin is ill-conditioned near ±1, the matrix entries are not.
    assert math.sin(f.pitch) == pytest.approx(-r[2, 0], abs=1e-9)
    assert math.sin(f.roll) == pytest.approx(r[2, 1], abs=1e-9)
    if abs(r[2, 2]) > 1e-9:  # exactly horizontal is a rounding tie
        assert f.hemisphere == (r[2, 2] >= 0)


def test_vectorized_matches_scalar():
    rng = np.random.default_rng(3)
    qs = rng.normal(size=(7, 5, 4))
    f = fused_angles(qs)
    assert f.pitch.shape == (7, 5) and f.hemisphere.shape == (7, 5)
    g = fused_angles(qs[2, 3])
    assert (f.pitch[2, 3], f.roll[2, 3], f.yaw[2, 3]) == pytest.approx((g.pitch, g.roll, g.yaw), abs=1e-15)


def test_pybullet_order_and_bad_input():
    assert np.array_equal(xyzw_to_wxyz(np.array([1.0, 2, 3, 4])), [4.0, 1, 2, 3])
    with pytest.raises(ValueError, match="length 4"):
        fused_angles(np.zeros(3))
    with pytest.raises(ValueError, match="zero quaternion"):
        fused_angles(np.zeros(4))
