"""Entropy of p_min on the real cost and its expected change ΔH by the innovation lookahead.

Loss (Hennig & Schuler 2012), entropy relative to the base measure u on representers z_i:
    H = −Σ_i p_i (log p_i + log u(z_i)).
Lookahead for a candidate a = (x, δ) with its own fidelity's noise σ²_n(δ) (Marco et al. 2017):
    L(a) = Σ_post(Z, a) / sqrt(σ²_post(a) + σ²_n(δ)),  Δμ_Z = L ω,  ΔΣ_Z = −L Lᵀ,  ω ~ N(0, 1),
    log p'_k(ω) = log p_k + ∂log p_k/∂Σ : ΔΣ + ½ ∂²log p_k/∂μ² : L Lᵀ + (∂log p_k/∂μ · L) ω,
renormalized per ω, and ΔH(a) = H − mean_ω H'(a). Since Z_k(M, S) = ∫ N(u; M, S) 1[u > 0] du obeys the
heat equation ∂Z/∂S = ½ ∂²Z/∂M², ∂log Z/∂S = ½ (∂²log Z/∂M² + g gᵀ) (EP's fixed point keeps this), and
the two deterministic terms collapse to −½ s_k², s_k = ∂log p_k/∂μ · L:
    log p'_k(ω) = log p_k + s_k ω − ½ s_k²,
so one matrix product G L (G the (N, N) EP gradient) per batch of candidates gives every prediction.
The ω (T of them, stratified normal quantiles) are fixed per iteration: common random numbers make ΔH a
smooth, comparable function of x and δ.

A sim candidate (δ = 0) covaries with the real representers only through k_sim, so ΔH(x, sim) → 0 once
the sim part is known there.
"""
from __future__ import annotations

import time

import numpy as np
from scipy.special import ndtri

from .epmgp import PMin, joint_min
from .gp import Posterior
from .representers import log_expected_improvement, sample_representers

_CHUNK = 256
# |s_k| above this puts log p'_k below log p_k − 5e7 + 2.5e4: p'_k is 0 beside any representer of moderate
# slope, clipped or not, and s² stays finite in float32 (a cost of 1e20 told to a GP with σ ≈ 25 gave s ≈ 1e19,
# s² = inf, ΔH = NaN: no candidate had a finite gain, and the study could not go on).
_MAX_SLOPE = 1e4


def _psd(sigma: np.ndarray, rel_floor: float = 1e-9) -> np.ndarray:
    """Σ with eigenvalues clipped at rel_floor·λ_max: representers bunch up near the minimum (EI puts
    them there), making Σ_Z singular to rounding (correlations 1 − 1e-10 measured on Forrester)."""
    lam, v = np.linalg.eigh(0.5 * (sigma + sigma.T))
    lam = np.maximum(lam, rel_floor * max(lam[-1], 1e-300))
    return (v * lam) @ v.T


class EntropySearch:
    """p_min on representers for one posterior, and ΔH for batches of candidates of either fidelity."""

    def __init__(self, posterior: Posterior, rng: np.random.Generator, n_representers: int = 50,
                 n_innovations: int = 100, incumbent: float | None = None):
        self.post = posterior
        dim = posterior.x_all.shape[1]
        if incumbent is None:
            incumbent = self.incumbent(posterior)
        self.eta = incumbent

        def log_u(x: np.ndarray) -> np.ndarray:
            m, v = posterior.mean_var(x, 1.0)
            return log_expected_improvement(m, v, incumbent)

        t0 = time.perf_counter()
        self.z, self.log_u = sample_representers(log_u, dim, n_representers, rng)
        self.mu_z, self.sigma_z, self.v_z = posterior.joint(self.z, 1.0)
        self.sigma_z = _psd(self.sigma_z)
        t1 = time.perf_counter()
        self.pmin: PMin = joint_min(self.mu_z, self.sigma_z)
        self.timings = {"representers": t1 - t0, "ep": time.perf_counter() - t1}
        self.n_evaluated = 0  # (candidate, fidelity) pairs whose ΔH was computed
        self.p = np.exp(self.pmin.logp)
        self.entropy = float(-(self.p * (self.pmin.logp + self.log_u)).sum())
        t = np.arange(n_innovations)
        self.omega = ndtri((t + 0.5) / n_innovations)
        self._omega32 = self.omega.astype(np.float32)
        self._logp32 = self.pmin.logp.astype(np.float32)
        self._log_u32 = self.log_u.astype(np.float32)

    @staticmethod
    def incumbent(posterior: Posterior) -> float:
        """η = min over told x of the posterior mean of J_real (the prior mean with no data)."""
        n = posterior.n_obs
        if n == 0:
            return float(posterior.kernel.mean(1.0))
        m, _ = posterior.mean_var(posterior.x_all[:n], 1.0)
        return float(m.min())

    def delta_h(self, x: np.ndarray, fidelities: tuple[float, ...] = (0.0, 1.0)) -> np.ndarray:
        """ΔH at candidates x (C, d) for each δ in `fidelities`: shape (C, len(fidelities))."""
        x = np.atleast_2d(np.asarray(x, float))
        self.n_evaluated += len(x) * len(fidelities)
        out = np.empty((len(x), len(fidelities)))
        for start in range(0, len(x), _CHUNK):
            xc = x[start:start + _CHUNK]
            ks, ke = self.post.parts(xc)  # shared by both fidelities
            ks_z, ke_z = self.post.kernel.parts(self.z, xc)
            for j, d in enumerate(fidelities):
                out[start:start + len(xc), j] = self._delta_h_from_parts(xc, ks, ke, ks_z + d * ke_z, d)
        return out

    def _delta_h_from_parts(self, x: np.ndarray, ks: np.ndarray, ke: np.ndarray, k_za: np.ndarray,
                            d: float) -> np.ndarray:
        kx = self.post.cross_from_parts(ks, ke, d)  # (n_all, C)
        v = self.post.solve_v(kx)
        var = self.post.kernel.diag(x, np.full(len(x), d)) - (v * v).sum(0)
        cov_za = k_za - self.v_z.T @ v  # Σ_post(Z, a): (N, C)
        lvec = cov_za / np.sqrt(np.maximum(var, 0.0) + self.post.kernel.noise_var(d) + 1e-300)
        s = (self.pmin.dlogp_dmu @ lvec).T  # (C, N)
        return self.entropy - self._expected_entropy(s)

    def _expected_entropy(self, s: np.ndarray) -> np.ndarray:
        """mean_ω H' for the per-candidate slopes s (C, N): log p' = log p + s ω − ½ s².

        The (C, T, N) tensor is float32: 3× faster exp/log, and its rounding (~1e-7 · H) is far below
        the ΔH differences that decide anything (the termination threshold is 1e-3 by default).
        """
        s = np.clip(s, -_MAX_SLOPE, _MAX_SLOPE).astype(np.float32)
        base = self._logp32[None, :] - 0.5 * s * s  # (C, N)
        lp = base[:, None, :] + s[:, None, :] * self._omega32[None, :, None]  # (C, T, N)
        lp -= lp.max(axis=2, keepdims=True)
        e = np.exp(lp)
        tot = e.sum(axis=2, keepdims=True)
        lp -= np.log(tot)
        e /= tot
        h = -(e * (lp + self._log_u32[None, None, :])).sum(axis=2, dtype=np.float64)  # (C, T)
        return h.mean(axis=1)

    def entropy_after(self, mu_z: np.ndarray, sigma_z: np.ndarray) -> float:
        """H of p_min for another posterior over the same representers (brute-force checks)."""
        pm = joint_min(mu_z, sigma_z)
        return float(-(np.exp(pm.logp) * (pm.logp + self.log_u)).sum())
