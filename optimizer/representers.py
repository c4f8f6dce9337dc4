"""Representer points z_1..z_N for p_min, drawn from the base measure u(x) ∝ EI(x) (Hennig & Schuler 2012).

EI of the real cost J_real under the posterior, for minimization, with incumbent η = the lowest posterior
*mean* of J_real at the data (not min y over fidelities: Emukit #468):
    EI(x) = σ(x) h(z),  z = (η − μ(x)) / σ(x),  h(z) = z Φ(z) + φ(z).
log EI is computed stably: h(z) = φ(z) (1 − |z| R(|z|)) for z < 0 with the Mills ratio R(t) = Φ(−t)/φ(t)
= √(π/2) erfcx(t/√2), and log h(z) ≈ log φ(z) − 2 log|z| in the far tail.

Sampling: sampling-importance-resampling from a uniform pool picks N starting points ∝ EI, then N
parallel Metropolis chains on log EI (Gaussian steps, one vectorized EI evaluation per step) spread them
out and break ties. log u(z_i) = log EI(z_i) is returned with the points (unnormalized: the constant
cancels in ΔH).
"""
from __future__ import annotations

from typing import Callable

import numpy as np
from scipy.special import erfcx, ndtr

_LOG_SQRT_2PI = 0.5 * np.log(2.0 * np.pi)


def log_h(z: np.ndarray) -> np.ndarray:
    """log(z Φ(z) + φ(z)), finite for every real z."""
    z = np.asarray(z, float)
    out = np.empty_like(z)
    pos = z >= 0
    zp = z[pos]
    out[pos] = np.log(zp * ndtr(zp) + np.exp(-0.5 * zp**2 - _LOG_SQRT_2PI))
    zn = -z[~pos]  # t = |z| > 0
    log_phi = -0.5 * zn**2 - _LOG_SQRT_2PI
    mid = zn < 25.0
    inner = 1.0 - zn[mid] * np.sqrt(np.pi / 2.0) * erfcx(zn[mid] / np.sqrt(2.0))
    res = np.empty_like(zn)
    res[mid] = log_phi[mid] + np.log(np.maximum(inner, 1e-300))
    res[~mid] = log_phi[~mid] - 2.0 * np.log(zn[~mid])
    out[~pos] = res
    return out


def log_expected_improvement(mean: np.ndarray, var: np.ndarray, incumbent: float) -> np.ndarray:
    sd = np.sqrt(np.maximum(var, 1e-300))
    return np.log(sd) + log_h((incumbent - mean) / sd)


def sample_representers(
    log_measure: Callable[[np.ndarray], np.ndarray],
    dim: int,
    n: int,
    rng: np.random.Generator,
    pool: int = 1000,
    steps: int = 12,
    step_size: float = 0.05,
) -> tuple[np.ndarray, np.ndarray]:
    """N points in the unit cube distributed ∝ exp(log_measure), and log_measure at them."""
    cand = rng.uniform(size=(pool, dim))
    lw = log_measure(cand)
    w = np.exp(lw - lw.max())
    w /= w.sum()
    # systematic resampling: low variance, keeps the pool's diversity
    pos = (rng.uniform() + np.arange(n)) / n
    idx = np.minimum(np.searchsorted(np.cumsum(w), pos), pool - 1)
    x = cand[idx].copy()
    lx = lw[idx].copy()
    for _ in range(steps):
        prop = x + step_size * rng.standard_normal(x.shape)
        inside = np.all((prop >= 0.0) & (prop <= 1.0), axis=1)
        lp = np.full(n, -np.inf)
        if inside.any():
            lp[inside] = log_measure(prop[inside])
        accept = np.log(rng.uniform(size=n)) < lp - lx
        x[accept] = prop[accept]
        lx[accept] = lp[accept]
    return x, lx
