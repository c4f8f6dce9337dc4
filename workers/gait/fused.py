"""Fused angles of a trunk orientation (Allgeuer & Behnke, "Fused Angles", IROS 2015; REFERENCE.md §5).

For a unit quaternion q = (w, x, y, z) that rotates body → world, with R its rotation matrix:

    fused pitch  θ = asin(−R₃₁) = asin(2(wy − xz))
    fused roll   φ = asin(R₃₂)  = asin(2(wx + yz))
    hemisphere   h = (R₃₃ ≥ 0),  R₃₃ = w² − x² − y² + z²   (True: the trunk is upright, z up)
    fused yaw    ψ = wrap(2·atan2(z, w)) ∈ (−π, π]

θ equals the ZYX Euler pitch; φ is *not* the Euler roll (it is the angle of the body's y axis to the
horizontal plane). The asin arguments are clamped to [−1, 1] against rounding. Every function accepts
any leading shape: q has shape (..., 4), the results have shape (...).

q need not be normalized (it is, first: q / ‖q‖; a norm that overflows is taken of q / max|q_i|), but it
must be finite: a NaN or inf component raises ValueError rather than passing for an orientation (the
clamps would otherwise turn NaN into θ = φ = −π/2, "upside down", a fall the gains did not cause).
"""
from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np


class FusedAngles(NamedTuple):
    pitch: np.ndarray | float  # θ, rad, positive = leaning forward (rotation about +y)
    roll: np.ndarray | float  # φ, rad, positive = leaning to the right (rotation about +x)
    yaw: np.ndarray | float  # ψ, rad
    hemisphere: np.ndarray | bool  # True when R₃₃ ≥ 0


def _components(q: np.ndarray) -> tuple[np.ndarray, ...]:
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise ValueError(f"a quaternion (w, x, y, z) needs a last axis of length 4, got shape {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError("quaternion has a non-finite component (NaN or inf): no orientation")
    with np.errstate(over="ignore"):  # an overflowing norm is handled just below
        norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if not np.all(np.isfinite(norm)):  # finite components whose squares overflow: same direction, scaled down
        big = np.max(np.abs(q), axis=-1, keepdims=True)
        q = q / np.where(big > 0, big, 1.0)  # a zero row stays zero (and is refused below)
        norm = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(norm < 1e-9):
        raise ValueError("zero quaternion has no orientation")
    q = q / norm
    return q[..., 0], q[..., 1], q[..., 2], q[..., 3]


def _out(value: np.ndarray) -> np.ndarray | float:
    return float(value) if np.ndim(value) == 0 else value


def _fused_scalar(q) -> FusedAngles:
    """One quaternion with math instead of numpy (the controller calls this every cycle)."""
    w, x, y, z = (float(v) for v in q)
    n = math.sqrt(w * w + x * x + y * y + z * z)
    if not math.isfinite(n):  # NaN/inf somewhere, or finite components whose squares overflow
        if not all(math.isfinite(v) for v in (w, x, y, z)):
            raise ValueError("quaternion has a non-finite component (NaN or inf): no orientation")
        big = max(abs(w), abs(x), abs(y), abs(z))
        w, x, y, z = w / big, x / big, y / big, z / big
        n = math.sqrt(w * w + x * x + y * y + z * z)
    if n < 1e-9:
        raise ValueError("zero quaternion has no orientation")
    w, x, y, z = w / n, x / n, y / n, z / n
    pitch = math.asin(min(1.0, max(-1.0, 2.0 * (w * y - x * z))))
    roll = math.asin(min(1.0, max(-1.0, 2.0 * (w * x + y * z))))
    yaw = 2.0 * math.atan2(z, w)
    yaw = yaw - 2 * math.pi if yaw > math.pi else yaw + 2 * math.pi if yaw <= -math.pi else yaw
    return FusedAngles(pitch, roll, yaw, (w * w - x * x - y * y + z * z) >= 0.0)


def fused_angles(q: np.ndarray) -> FusedAngles:
    """Fused pitch, roll, yaw and hemisphere of q = (w, x, y, z) (shape (..., 4))."""
    if np.shape(q) == (4,):
        return _fused_scalar(q)
    w, x, y, z = _components(q)
    pitch = np.arcsin(np.clip(2.0 * (w * y - x * z), -1.0, 1.0))
    roll = np.arcsin(np.clip(2.0 * (w * x + y * z), -1.0, 1.0))
    yaw = 2.0 * np.arctan2(z, w)
    yaw = np.where(yaw > np.pi, yaw - 2 * np.pi, np.where(yaw <= -np.pi, yaw + 2 * np.pi, yaw))
    hemisphere = (w * w - x * x - y * y + z * z) >= 0.0
    return FusedAngles(_out(pitch), _out(roll), _out(yaw), bool(hemisphere) if np.ndim(hemisphere) == 0
                       else hemisphere)


def xyzw_to_wxyz(q_xyzw: np.ndarray) -> np.ndarray:
    """Reorder PyBullet's [x, y, z, w] quaternion to (w, x, y, z)."""
    q = np.asarray(q_xyzw, dtype=float)
    return np.concatenate([q[..., 3:4], q[..., 0:3]], axis=-1)
