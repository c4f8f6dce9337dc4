"""Attitude estimation from the CM730's gyro and accelerometer: a nonlinear complementary filter.

Mahony, Hamel & Pflimlin (IEEE TAC 2008), "explicit complementary filter" form. With q = (w, x, y, z)
the trunk orientation (body → world), R(q) its rotation matrix, ω the gyro (rad/s, body frame) and a the
accelerometer (specific force, body frame; at rest a = Rᵀ(0, 0, g), i.e. it points *up*):

    v̂ = Rᵀ e_z                      (where the filter believes "up" is, in the body frame)
    e  = (a/|a|) × v̂               (rotation error that tilts v̂ onto the measured up)
    q⁻ = q ⊗ exp(½ (ω − b) dt)      (predict with the gyro; v̂ and e are taken at q⁻)
    b ← b − k_I e dt                (gyro-bias estimate)
    q ← q⁻ ⊗ exp(½ k_P e dt)

Roll and pitch are corrected by gravity; yaw is gyro-integrated only (no magnetometer). The correction
is down-weighted when |a| departs from g (the trunk accelerates, e.g. at heel strike or in a fall), so
that impacts do not tilt the estimate. Time constant of the tilt correction ≈ 1/k_P.

Gains: while the robot walks, the trunk's accelerations bias the accelerometer's tilt (measured on the
emulated robot: the accelerometer-only pitch is off by −0.02 rad on average over a walk, −0.07 rad in
some seconds). The correction pulls the estimate towards that bias with rate k_P, so the default is a
slow k_P = 0.2 /s (5 s): over a 10 s walk the estimate's pitch error stays ≈ −0.02 rad, where k_P = 1
gave −0.06. k_I = 0 by default: a bias loop slow enough not to chase the walking bias would not
converge within a trial; the gyro is assumed calibrated at start-up (a residual bias b gives a steady
tilt error b / k_P, 0.01 rad for b = 0.002 rad/s). `set_bias` takes a calibrated bias.
"""
from __future__ import annotations

import numpy as np

G = 9.81


def quat_multiply(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return np.array([
        pw * qw - px * qx - py * qy - pz * qz,
        pw * qx + px * qw + py * qz - pz * qy,
        pw * qy - px * qz + py * qw + pz * qx,
        pw * qz + px * qy - py * qx + pz * qw,
    ])


def quat_from_rotvec(v: np.ndarray) -> np.ndarray:
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.array([1.0, 0.5 * v[0], 0.5 * v[1], 0.5 * v[2]]) / np.sqrt(1 + 0.25 * angle * angle)
    axis = np.asarray(v) / angle
    return np.concatenate([[np.cos(angle / 2)], np.sin(angle / 2) * axis])


def up_in_body(q: np.ndarray) -> np.ndarray:
    """Rᵀ e_z: the third row of R(q)."""
    w, x, y, z = q
    return np.array([2 * (x * z - w * y), 2 * (y * z + w * x), w * w - x * x - y * y + z * z])


def tilt_from_gravity(acc: np.ndarray) -> np.ndarray:
    """The yaw-free orientation whose up vector in the body frame is acc/|acc|."""
    a = np.asarray(acc, float)
    n = np.linalg.norm(a)
    if n < 1e-6:
        return np.array([1.0, 0.0, 0.0, 0.0])
    u = a / n
    # the shortest rotation taking body-frame u to e_z, as body → world
    axis = np.cross(u, [0.0, 0.0, 1.0])
    s, c = np.linalg.norm(axis), u[2]
    if s < 1e-9:
        return np.array([1.0, 0.0, 0.0, 0.0]) if c > 0 else np.array([0.0, 1.0, 0.0, 0.0])
    return quat_from_rotvec(axis / s * np.arctan2(s, c))


class AttitudeFilter:
    """Complementary filter state: orientation q and gyro bias b; `update(gyro, acc, dt) -> q`."""

    def __init__(self, k_p: float = 0.2, k_i: float = 0.0, acc_tolerance: float = 0.3) -> None:
        self.k_p = k_p
        self.k_i = k_i
        self.acc_tolerance = acc_tolerance  # relative deviation of |a| from g at which trust drops to 0
        self.q = np.array([1.0, 0.0, 0.0, 0.0])
        self.bias = np.zeros(3)
        self.initialized = False

    def reset(self, acc: np.ndarray | None = None, keep_bias: bool = False) -> np.ndarray:
        """Start from the tilt the accelerometer shows (yaw 0), or upright if acc is None."""
        self.q = tilt_from_gravity(acc) if acc is not None else np.array([1.0, 0.0, 0.0, 0.0])
        if not keep_bias:
            self.bias = np.zeros(3)
        self.initialized = acc is not None
        return self.q.copy()

    def set_bias(self, bias: np.ndarray) -> None:
        """The gyro bias b measured at standstill (the mean gyro reading)."""
        self.bias = np.asarray(bias, float).copy()

    def update(self, gyro: np.ndarray, acc: np.ndarray, dt: float) -> np.ndarray:
        gyro, acc = np.asarray(gyro, float), np.asarray(acc, float)
        if not self.initialized:
            return self.reset(acc)
        # predict with the gyro, then correct the prediction towards the measured up (no one-step lag)
        q = quat_multiply(self.q, quat_from_rotvec((gyro - self.bias) * dt))
        n = np.linalg.norm(acc)
        weight = max(0.0, 1.0 - abs(n - G) / (self.acc_tolerance * G)) if n > 1e-6 else 0.0
        if weight > 0:
            error = np.cross(acc / n, up_in_body(q)) * weight
            self.bias -= self.k_i * error * dt
            q = quat_multiply(q, quat_from_rotvec(self.k_p * error * dt))
        self.q = q / np.linalg.norm(q)
        return self.q.copy()
