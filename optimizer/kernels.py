"""Rational Quadratic kernel and the multi-fidelity kernel of MF-ES (Marco et al., ICRA 2017).

Rational Quadratic, per-dimension lengthscales l_d:
    r²(x, x') = Σ_d (x_d − x'_d)² / l_d²,        k_RQ(x, x') = σ² (1 + r² / (2α))^(−α).

Multi-fidelity kernel on the augmented input a = (x, δ), δ = 0 for "sim", 1 for "real":
    k(a_i, a_j) = k_sim(x_i, x_j) + δ_i δ_j k_ε(x_i, x_j),     prior mean m(a) = μ_sim + δ μ_ε,
so that J_real = J_sim + ε with J_sim ~ GP(μ_sim, k_sim) and ε ~ GP(μ_ε, k_ε) independent.
Observation noise is per fidelity: σ²_n(δ) = σ²_n,sim + δ σ²_n,ε.

Inputs here are already scaled to the unit cube; lengthscales are then fractions of the range.
"""
from __future__ import annotations

from dataclasses import dataclass, replace

import numpy as np


@dataclass(frozen=True)
class RationalQuadratic:
    """k(x, x') = σ² (1 + r²/(2α))^(−α) with r² = Σ_d ((x_d − x'_d)/l_d)²."""

    sigma: float
    alpha: float
    lengthscales: np.ndarray  # shape (d,)

    def sq_dist(self, xa: np.ndarray, xb: np.ndarray) -> np.ndarray:
        """r² between rows of xa (n, d) and xb (m, d): shape (n, m)."""
        a = xa / self.lengthscales
        b = xb / self.lengthscales
        r2 = (a * a).sum(1)[:, None] + (b * b).sum(1)[None, :] - 2.0 * a @ b.T
        return np.maximum(r2, 0.0)

    def of_r2(self, r2: np.ndarray) -> np.ndarray:
        return self.sigma**2 * (1.0 + r2 / (2.0 * self.alpha)) ** (-self.alpha)

    def __call__(self, xa: np.ndarray, xb: np.ndarray) -> np.ndarray:
        return self.of_r2(self.sq_dist(xa, xb))

    def diag(self, x: np.ndarray) -> np.ndarray:
        return np.full(len(x), self.sigma**2)


@dataclass(frozen=True)
class MultiFidelityKernel:
    """k(a_i, a_j) = k_sim(x_i, x_j) + δ_i δ_j k_ε(x_i, x_j) and its prior mean and noise."""

    k_sim: RationalQuadratic
    k_err: RationalQuadratic
    mean_sim: float
    mean_err: float
    noise_sim: float  # observation noise std of a sim trial
    noise_err: float  # extra noise std of a real trial: σ²_n,real = σ²_n,sim + σ²_n,ε

    @classmethod
    def build(
        cls,
        dim: int,
        lengthscale_fraction: float | np.ndarray = 0.125,
        alpha: float = 0.25,
        sigma_sim: float = 2.48,
        sigma_error: float = 2.07,
        mean_sim: float = 53.3502,
        mean_error: float = -37.1385,
        noise_sim: float = 0.001,
        noise_error: float = 0.05,
    ) -> "MultiFidelityKernel":
        ls = np.broadcast_to(np.asarray(lengthscale_fraction, dtype=float), (dim,)).copy()
        if np.any(ls <= 0) or alpha <= 0 or sigma_sim <= 0 or sigma_error < 0:
            raise ValueError("lengthscales, alpha and sigma_sim must be > 0 and sigma_error >= 0")
        if noise_sim < 0 or noise_error < 0:
            raise ValueError("noise standard deviations must be >= 0")
        return cls(
            RationalQuadratic(float(sigma_sim), float(alpha), ls),
            RationalQuadratic(float(sigma_error), float(alpha), ls.copy()),
            float(mean_sim), float(mean_error), float(noise_sim), float(noise_error),
        )

    def with_params(self, **changes: object) -> "MultiFidelityKernel":
        return replace(self, **changes)

    def parts(self, xa: np.ndarray, xb: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(k_sim(xa, xb), k_ε(xa, xb)); both RQ parts share r² when their lengthscales agree."""
        if np.array_equal(self.k_sim.lengthscales, self.k_err.lengthscales) and self.k_sim.alpha == self.k_err.alpha:
            r2 = self.k_sim.sq_dist(xa, xb)
            base = (1.0 + r2 / (2.0 * self.k_sim.alpha)) ** (-self.k_sim.alpha)
            return self.k_sim.sigma**2 * base, self.k_err.sigma**2 * base
        return self.k_sim(xa, xb), self.k_err(xa, xb)

    @staticmethod
    def combine(ks: np.ndarray, ke: np.ndarray, da: np.ndarray, db: np.ndarray) -> np.ndarray:
        return ks + np.outer(da, db) * ke

    def __call__(self, xa: np.ndarray, da: np.ndarray, xb: np.ndarray, db: np.ndarray) -> np.ndarray:
        """Covariance between augmented inputs (xa, δa) (n,) and (xb, δb) (m,): shape (n, m)."""
        ks, ke = self.parts(xa, xb)
        return self.combine(ks, ke, np.asarray(da, float), np.asarray(db, float))

    def diag(self, x: np.ndarray, d: np.ndarray) -> np.ndarray:
        return self.k_sim.sigma**2 + np.asarray(d, float) * self.k_err.sigma**2

    def mean(self, d: np.ndarray) -> np.ndarray:
        return self.mean_sim + np.asarray(d, float) * self.mean_err

    def noise_var(self, d: np.ndarray) -> np.ndarray:
        return self.noise_sim**2 + np.asarray(d, float) * self.noise_err**2
