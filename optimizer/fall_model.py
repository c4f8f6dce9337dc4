"""Probability that a trial falls: a GP classifier on the told `fell` flags (Laplace, probit likelihood).

Latent g(a) ~ GP(m₀, k) on the augmented input a = (x, δ) with the multi-fidelity kernel structure, so a
fall in simulation raises the predicted fall probability of the real robot nearby (through k_sim) while
k_ε lets the real robot differ. Labels y_i = +1 fell, −1 walked; p(y | g) = Φ(y g).
Laplace approximation (Rasmussen & Williams 2006, Alg. 3.1 and 3.2): Newton iterations for the mode ĝ,
W = −∇∇ log p(y | ĝ) = r² + y ĝ r with r = φ(ĝ)/Φ(y ĝ), B = I + W^½ K W^½, and the predictive
    E[g*] = m₀ + k*ᵀ ∇log p(y | ĝ),  V[g*] = k** − vᵀv,  v = L_B⁻¹ W^½ k*,
    P(fall*) = Φ(E[g*] / sqrt(1 + V[g*])).
m₀ is set so that an unexplored point has the prior fall probability p₀.
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import cho_solve, solve_triangular
from scipy.special import log_ndtr, ndtr, ndtri

from .kernels import MultiFidelityKernel


class FallModel:
    def __init__(self, kernel: MultiFidelityKernel, prior_probability: float = 0.1, newton_iters: int = 30):
        if not 0.0 < prior_probability < 1.0:
            raise ValueError("prior fall probability must be in (0, 1)")
        self.kernel = kernel
        self.prior_probability = float(prior_probability)  # p₀
        prior_var_real = kernel.k_sim.sigma**2 + kernel.k_err.sigma**2
        self.m0 = float(ndtri(prior_probability) * np.sqrt(1.0 + prior_var_real))
        self.newton_iters = newton_iters
        self._fitted: tuple | None = None
        self._data: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None

    def fit(self, x: np.ndarray, d: np.ndarray, fell: np.ndarray) -> None:
        x, d = np.asarray(x, float), np.asarray(d, float)
        y = np.where(np.asarray(fell, bool), 1.0, -1.0)
        self._data = (x, d, y)
        self._fitted = self._laplace(x, d, y) if len(y) else None

    def _laplace(self, x: np.ndarray, d: np.ndarray, y: np.ndarray) -> tuple:
        k = self.kernel(x, d, x, d) + 1e-8 * np.eye(len(y))
        g = np.full(len(y), self.m0)
        eye = np.eye(len(y))
        for _ in range(self.newton_iters):
            z = y * g
            r = np.exp(-0.5 * g * g - 0.5 * np.log(2 * np.pi) - log_ndtr(z))
            grad = y * r
            w = r * r + z * r
            sw = np.sqrt(w)
            lb = np.linalg.cholesky(eye + sw[:, None] * k * sw[None, :])
            b = w * (g - self.m0) + grad
            a = b - sw * cho_solve((lb, True), sw * (k @ b))
            g_new = self.m0 + k @ a
            if np.max(np.abs(g_new - g)) < 1e-8:
                g = g_new
                break
            g = g_new
        z = y * g
        r = np.exp(-0.5 * g * g - 0.5 * np.log(2 * np.pi) - log_ndtr(z))
        grad = y * r
        sw = np.sqrt(r * r + z * r)
        lb = np.linalg.cholesky(eye + sw[:, None] * k * sw[None, :])
        return grad, sw, lb

    def probability(self, x: np.ndarray, d: float = 1.0) -> np.ndarray:
        """P(fall) at points x (m, dim) of fidelity δ = d."""
        x = np.atleast_2d(np.asarray(x, float))
        dd = np.full(len(x), float(d))
        kss = self.kernel.diag(x, dd)
        if self._fitted is None or self._data is None:
            return ndtr(self.m0 / np.sqrt(1.0 + kss))
        xt, dt, _ = self._data
        grad, sw, lb = self._fitted
        ks = self.kernel(xt, dt, x, dd)  # (n, m)
        mean = self.m0 + ks.T @ grad
        v = solve_triangular(lb, sw[:, None] * ks, lower=True, check_finite=False)
        var = np.maximum(kss - (v * v).sum(0), 0.0)
        return ndtr(mean / np.sqrt(1.0 + var))
