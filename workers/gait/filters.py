"""Signal filters of the fused-angle feedback pipeline (Allgeuer & Behnke 2016; REFERENCE.md §6).

Each filter is a small stateful object fed one sample per control cycle (`update(x) -> y`), plus a
pure function of the formula so that tests can check one against the other.

- Mean filter over the last N samples:  y[n] = (1/M) Σ_{k=0}^{M−1} x[n−k],  M = min(N, n+1).
- Smooth deadband of radius r:
      SD(x, r) = x − sign(x)·r          if |x| ≥ 2r
               = sign(x)·x² / (4r)      otherwise          (identity when r = 0)
  continuous with a continuous first derivative at |x| = 2r (value r, slope 1).
- Weighted line of best fit over the last N samples at times t_k = −k·dt (k = 0 newest), weights w_k:
      slope = Σ w_k (t_k − t̄)(x_k − x̄) / Σ w_k (t_k − t̄)²,   t̄ = Σ w_k t_k / Σ w_k, x̄ likewise;
  the derivative estimate in units of x per second (0 until two samples are in).
- Exponentially weighted integrator with half-life T½:
      I[n] = x[n] + a·I[n−1],  a = 0.5^(dt / T½)
  (the sum of past samples with weights halving every T½ seconds; a = 0 when T½ = 0).
"""
from __future__ import annotations

import math
from collections import deque

import numpy as np


def smooth_deadband(x: np.ndarray | float, r: float) -> np.ndarray | float:
    """SD(x, r) as above, elementwise."""
    if not r >= 0:  # also NaN, which would make every output NaN
        raise ValueError(f"deadband radius must be ≥ 0, got {r}")
    if r == 0:
        return x
    if isinstance(x, float):  # the per-cycle scalar path, without numpy's overhead
        ax = abs(x)
        return x - math.copysign(r, x) if ax >= 2 * r else math.copysign(x * x / (4 * r), x)
    xa = np.asarray(x, dtype=float)
    ax = np.abs(xa)
    y = np.where(ax >= 2 * r, xa - np.sign(xa) * r, np.sign(xa) * xa * xa / (4 * r))
    return float(y) if np.ndim(y) == 0 else y


def line_of_best_fit_slope(samples: np.ndarray, dt: float, weights: np.ndarray | None = None) -> float:
    """Slope (per second) of the weighted least-squares line through samples[0..M−1], oldest first."""
    x = np.asarray(samples, dtype=float)
    m = x.size
    if m < 2:
        return 0.0
    t = (np.arange(m) - (m - 1)) * dt  # newest at t = 0
    w = np.ones(m) if weights is None else np.asarray(weights, dtype=float)[-m:]
    sw = w.sum()
    tm, xm = (w * t).sum() / sw, (w * x).sum() / sw
    den = (w * (t - tm) ** 2).sum()
    return float((w * (t - tm) * (x - xm)).sum() / den) if den > 0 else 0.0


class MeanFilter:
    """Mean of the last N samples (fewer while filling), O(1) per update."""

    def __init__(self, n: int) -> None:
        if n < 1:
            raise ValueError(f"mean filter length must be ≥ 1, got {n}")
        self.n = n
        self._buf: deque[float] = deque(maxlen=n)
        self._sum = 0.0
        self._count = 0

    def reset(self) -> None:
        self._buf.clear()
        self._sum = 0.0
        self._count = 0

    def update(self, x: float) -> float:
        if len(self._buf) == self.n:
            self._sum -= self._buf[0]
        self._buf.append(float(x))
        self._sum += float(x)
        self._count += 1
        if self._count % 1024 == 0:  # re-sum now and then so that rounding in the running sum cannot drift
            self._sum = float(sum(self._buf))
        return self._sum / len(self._buf)


class LineOfBestFitDerivative:
    """Slope of a weighted line of best fit over the last N samples (x per second).

    weights: length-N weights, oldest first (default uniform). Uniform weights over N samples give a
    delay of (N − 1)/2 samples; weights rising towards the newest sample shorten it.
    """

    def __init__(self, n: int, dt: float, weights: np.ndarray | None = None) -> None:
        if n < 2:
            raise ValueError(f"line of best fit needs ≥ 2 samples, got {n}")
        if weights is not None and len(weights) != n:
            raise ValueError(f"need {n} weights, got {len(weights)}")
        self.n, self.dt = n, dt
        self.weights = None if weights is None else np.asarray(weights, dtype=float)
        self._buf: deque[float] = deque(maxlen=n)
        # slope = Σ c_k x_k with c_k = w_k (t_k − t̄) / Σ w (t − t̄)² (the x̄ term vanishes because
        # Σ w_k (t_k − t̄) = 0): one coefficient vector per fill level, computed once
        self._coef = [[0.0] * m if m < 2 else
                      [float(line_of_best_fit_slope(np.eye(m)[k], dt, self.weights)) for k in range(m)]
                      for m in range(n + 1)]

    def reset(self) -> None:
        self._buf.clear()

    def update(self, x: float) -> float:
        self._buf.append(float(x))
        return math.fsum(c * v for c, v in zip(self._coef[len(self._buf)], self._buf))


class ExpIntegrator:
    """I[n] = x[n] + a·I[n−1] with a = 0.5^(dt / half_life)."""

    def __init__(self, half_life: float, dt: float) -> None:
        if not half_life >= 0:  # also NaN: a = 0.5^NaN would make I NaN for ever
            raise ValueError(f"half-life must be ≥ 0, got {half_life}")
        self.a = 0.0 if half_life == 0 else 0.5 ** (dt / half_life)
        self.value = 0.0

    def reset(self) -> None:
        self.value = 0.0

    def update(self, x: float) -> float:
        self.value = float(x) + self.a * self.value
        return self.value
