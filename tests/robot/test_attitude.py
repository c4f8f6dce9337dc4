"""Attitude filter against known motions: static tilts, constant-rate rotations, a biased gyro."""
from __future__ import annotations

import numpy as np
import pytest

from simreal.workers.gait.fused import fused_angles
from simreal.workers.robot.attitude import (
    G,
    AttitudeFilter,
    quat_from_rotvec,
    quat_multiply,
    tilt_from_gravity,
    up_in_body,
)

DT = 0.01


def _acc_at_rest(q: np.ndarray) -> np.ndarray:
    return G * up_in_body(q)


@pytest.mark.parametrize("pitch, roll", [(0.2, 0.0), (0.0, -0.3), (0.15, 0.1)])
def test_initial_tilt_from_gravity(pitch, roll):
    truth = quat_multiply(quat_from_rotvec([0, pitch, 0]), quat_from_rotvec([roll, 0, 0]))
    est = tilt_from_gravity(_acc_at_rest(truth))
    f_est, f_true = fused_angles(est), fused_angles(truth)
    assert f_est.pitch == pytest.approx(f_true.pitch, abs=1e-9)
    assert f_est.roll == pytest.approx(f_true.roll, abs=1e-9)


def test_converges_to_a_static_tilt_from_a_wrong_start():
    truth = quat_from_rotvec([0.0, 0.25, 0.0])
    f = AttitudeFilter(k_p=1.0)
    f.reset()  # believes upright; the robot leans forward 0.25 rad
    for _ in range(500):  # 5 s, five time constants
        q = f.update(np.zeros(3), _acc_at_rest(truth), DT)
    assert fused_angles(q).pitch == pytest.approx(0.25, abs=0.01)


def test_tracks_a_constant_roll_rate():
    """Rolling at 0.5 rad/s for 1 s with a consistent accelerometer: the estimate follows the truth."""
    f = AttitudeFilter()
    truth = np.array([1.0, 0.0, 0.0, 0.0])
    f.reset(_acc_at_rest(truth))
    omega = np.array([0.5, 0.0, 0.0])
    for _ in range(100):
        truth = quat_multiply(truth, quat_from_rotvec(omega * DT))
        q = f.update(omega, _acc_at_rest(truth), DT)
    assert fused_angles(q).roll == pytest.approx(fused_angles(truth).roll, abs=1e-3)
    assert fused_angles(truth).roll == pytest.approx(0.5, abs=1e-6)


def test_yaw_is_integrated_from_the_gyro():
    f = AttitudeFilter()
    f.reset(np.array([0, 0, G]))
    for _ in range(100):
        q = f.update(np.array([0.0, 0.0, 0.3]), np.array([0, 0, G]), DT)
    assert fused_angles(q).yaw == pytest.approx(0.3, abs=1e-6)


def test_gyro_bias_does_not_drift_the_tilt():
    """A constant 0.02 rad/s roll-gyro bias on a robot at rest: gravity holds the roll near zero (an
    integrated gyro would drift 0.6 rad in 30 s) and the bias estimate converges towards it."""
    f = AttitudeFilter(k_p=1.0, k_i=0.05)
    f.reset(np.array([0, 0, G]))
    for _ in range(3000):
        q = f.update(np.array([0.02, 0.0, 0.0]), np.array([0, 0, G]), DT)
    assert abs(fused_angles(q).roll) < 0.005
    assert f.bias[0] == pytest.approx(0.02, abs=0.005)


def test_impacts_do_not_tilt_the_estimate():
    """A 3 g spike along x (heel strike) for 50 ms is ignored: |a| is far from g."""
    f = AttitudeFilter()
    f.reset(np.array([0, 0, G]))
    for i in range(100):
        acc = np.array([3 * G, 0, G]) if 20 <= i < 25 else np.array([0, 0, G])
        q = f.update(np.zeros(3), acc, DT)
    assert abs(fused_angles(q).pitch) < 1e-9
