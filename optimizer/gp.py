"""Multi-fidelity GP posterior with pending points (Rasmussen & Williams 2006, Alg. 2.1).

Data: augmented inputs a_i = (x_i, δ_i), values y_i, noise σ²_n(δ_i). With K = k(A, A) + diag(σ²_n),
L = chol(K + jitter·I) and α = L⁻ᵀ L⁻¹ (y − m(A)):
    μ(a)      = m(a) + k(a, A) α
    k_post(a, b) = k(a, b) − v(a)ᵀ v(b),     v(a) = L⁻¹ k(A, a).

Pending points P (asked, not told) change the covariance but not the mean: conditioning on an unknown
value leaves E[f] unchanged and shrinks the covariance exactly as a real observation would. So the
posterior used for decisions factors chol(K_[A;P]) (whose leading block is L, extended row by row) while
the mean keeps the α of the told data only.

Cholesky factors grow incrementally: appending a point costs one triangular solve, O(n²).
"""
from __future__ import annotations

import numpy as np
from scipy.linalg import cho_solve, solve_triangular

from .kernels import MultiFidelityKernel

_JITTER_REL = 1e-10


def _chol(k: np.ndarray, scale: float) -> tuple[np.ndarray, float]:
    """Cholesky with escalating jitter (relative to the prior variance scale)."""
    jitter = _JITTER_REL * scale
    for _ in range(8):
        try:
            return np.linalg.cholesky(k + jitter * np.eye(len(k))), jitter
        except np.linalg.LinAlgError:
            jitter *= 10.0
    raise np.linalg.LinAlgError("kernel matrix is not positive definite even with jitter")


def _extend_chol(l: np.ndarray, k_new: np.ndarray, k_cross: np.ndarray) -> np.ndarray | None:
    """chol([[K, k_cross], [k_crossᵀ, k_new]]) from L = chol(K); None when not positive definite."""
    n, m = len(l), len(k_new)
    if n == 0:
        try:
            return np.linalg.cholesky(k_new)
        except np.linalg.LinAlgError:
            return None
    b = solve_triangular(l, k_cross, lower=True, check_finite=False)  # (n, m)
    schur = k_new - b.T @ b
    try:
        c = np.linalg.cholesky(schur)
    except np.linalg.LinAlgError:
        return None
    out = np.zeros((n + m, n + m))
    out[:n, :n] = l
    out[n:, :n] = b.T
    out[n:, n:] = c
    return out


class Posterior:
    """The GP posterior given told data (mean) and told + pending points (covariance)."""

    def __init__(self, kernel: MultiFidelityKernel, x_all: np.ndarray, d_all: np.ndarray,
                 l_all: np.ndarray, alpha_obs: np.ndarray, n_obs: int):
        self.kernel = kernel
        self.x_all, self.d_all, self.l_all = x_all, d_all, l_all
        self.alpha_obs, self.n_obs = alpha_obs, n_obs
        # L⁻¹ once (n³/3): every later v = L⁻¹ k is one matrix product instead of a triangular solve
        n = len(l_all)
        self.l_inv = solve_triangular(l_all, np.eye(n), lower=True, check_finite=False) if n else l_all

    def parts(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """k_sim and k_ε between x (m, d) and all conditioning points: shapes (m, n_all)."""
        return self.kernel.parts(x, self.x_all)

    def cross_from_parts(self, ks: np.ndarray, ke: np.ndarray, d: float) -> np.ndarray:
        """k(A_all, (x, δ)) of shape (n_all, m) for candidates of one fidelity δ."""
        return (ks + d * ke * self.d_all[None, :]).T

    def mean_from_cross(self, kx: np.ndarray, d: float) -> np.ndarray:
        return self.kernel.mean(d) + kx[: self.n_obs].T @ self.alpha_obs

    def solve_v(self, kx: np.ndarray) -> np.ndarray:
        if len(self.l_all) == 0:
            return np.zeros((0, kx.shape[1]))
        return self.l_inv @ kx

    def mean_var(self, x: np.ndarray, d: float) -> tuple[np.ndarray, np.ndarray]:
        """Posterior mean and latent (noise-free) variance at points x of fidelity δ = d."""
        ks, ke = self.parts(x)
        kx = self.cross_from_parts(ks, ke, d)
        v = self.solve_v(kx)
        var = self.kernel.diag(x, np.full(len(x), d)) - (v * v).sum(0)
        return self.mean_from_cross(kx, d), np.maximum(var, 1e-300)

    def joint(self, x: np.ndarray, d: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Mean (m,), covariance (m, m) and v = L⁻¹ k(A, x) (n_all, m) at points x of fidelity d."""
        ks, ke = self.parts(x)
        kx = self.cross_from_parts(ks, ke, d)
        v = self.solve_v(kx)
        dd = np.full(len(x), float(d))
        cov = self.kernel(x, dd, x, dd) - v.T @ v
        return self.mean_from_cross(kx, d), 0.5 * (cov + cov.T), v


class MultiFidelityGP:
    """Told data with an incrementally grown Cholesky factor; `posterior(pending)` adds pending points."""

    def __init__(self, kernel: MultiFidelityKernel, dim: int):
        self.kernel = kernel
        self.dim = dim
        self.x = np.zeros((0, dim))
        self.d = np.zeros(0)
        self.y = np.zeros(0)
        self._l = np.zeros((0, 0))
        self._alpha = np.zeros(0)
        self._scale = kernel.k_sim.sigma**2 + kernel.k_err.sigma**2

    def __len__(self) -> int:
        return len(self.y)

    def _k_block(self, xa: np.ndarray, da: np.ndarray, xb: np.ndarray, db: np.ndarray) -> np.ndarray:
        return self.kernel(xa, da, xb, db)

    def _noisy(self, x: np.ndarray, d: np.ndarray) -> np.ndarray:
        k = self.kernel(x, d, x, d)
        return k + np.diag(self.kernel.noise_var(d) + _JITTER_REL * self._scale)

    def _refactor(self) -> None:
        if len(self.y) == 0:
            self._l, self._alpha = np.zeros((0, 0)), np.zeros(0)
            return
        k = self.kernel(self.x, self.d, self.x, self.d) + np.diag(self.kernel.noise_var(self.d))
        self._l, _ = _chol(k, self._scale)
        self._update_alpha()

    def _update_alpha(self) -> None:
        r = self.y - self.kernel.mean(self.d)
        self._alpha = cho_solve((self._l, True), r, check_finite=False)

    def set_kernel(self, kernel: MultiFidelityKernel) -> None:
        self.kernel = kernel
        self._scale = kernel.k_sim.sigma**2 + kernel.k_err.sigma**2
        self._refactor()

    def add(self, x: np.ndarray, d: float, y: float) -> None:
        """Condition on one more observation: O(n²) extension of the Cholesky factor."""
        x = np.asarray(x, float).reshape(1, self.dim)
        dd = np.array([float(d)])
        ext = _extend_chol(self._l, self._noisy(x, dd), self._k_block(self.x, self.d, x, dd))
        self.x = np.vstack([self.x, x])
        self.d = np.append(self.d, float(d))
        self.y = np.append(self.y, float(y))
        if ext is None:
            self._refactor()
        else:
            self._l = ext
            self._update_alpha()

    def posterior(self, pending_x: np.ndarray | None = None, pending_d: np.ndarray | None = None) -> Posterior:
        l_all, x_all, d_all = self._l, self.x, self.d
        if pending_x is not None and len(pending_x):
            px, pd = np.asarray(pending_x, float), np.asarray(pending_d, float)
            ext = _extend_chol(self._l, self._noisy(px, pd), self._k_block(self.x, self.d, px, pd))
            if ext is None:  # pending points (almost) duplicating others: full factor with jitter
                x_all, d_all = np.vstack([self.x, px]), np.concatenate([self.d, pd])
                k = self.kernel(x_all, d_all, x_all, d_all) + np.diag(self.kernel.noise_var(d_all))
                ext, _ = _chol(k, self._scale)
            l_all = ext
            x_all, d_all = np.vstack([self.x, px]), np.concatenate([self.d, pd])
        return Posterior(self.kernel, x_all, d_all, l_all, self._alpha, len(self.y))

    def neg_log_marginal_likelihood(self, kernel: MultiFidelityKernel) -> float:
        """−log p(y | A, θ) = ½ rᵀK⁻¹r + Σ log L_ii + n/2 log 2π for the kernel θ (type-II ML)."""
        if len(self.y) == 0:
            return 0.0
        k = kernel(self.x, self.d, self.x, self.d) + np.diag(kernel.noise_var(self.d))
        scale = kernel.k_sim.sigma**2 + kernel.k_err.sigma**2
        l, _ = _chol(k, scale)
        r = self.y - kernel.mean(self.d)
        a = solve_triangular(l, r, lower=True, check_finite=False)
        return float(0.5 * a @ a + np.log(np.diag(l)).sum() + 0.5 * len(r) * np.log(2 * np.pi))
