"""GP posterior: incremental Cholesky, pending points, type-II fit."""
import numpy as np
import pytest

from simreal.optimizer.gp import MultiFidelityGP
from simreal.optimizer.hyperfit import fit_hyperparameters
from simreal.optimizer.kernels import MultiFidelityKernel


def _data(n=30, seed=0):
    rng = np.random.default_rng(seed)
    x = rng.uniform(size=(n, 2))
    d = (rng.uniform(size=n) < 0.3).astype(float)
    y = np.sin(5 * x[:, 0]) + x[:, 1] + 0.5 * d * np.cos(3 * x[:, 1])
    return x, d, y


def _kernel():
    return MultiFidelityKernel.build(2, 0.2, 0.25, 1.0, 0.5, 0.0, 0.0, 0.01, 0.05)


def test_incremental_cholesky_equals_direct_posterior():
    k = _kernel()
    x, d, y = _data()
    gp = MultiFidelityGP(k, 2)
    for xi, di, yi in zip(x, d, y):
        gp.add(xi, di, yi)
    xs = np.random.default_rng(5).uniform(size=(15, 2))
    mean, var = gp.posterior().mean_var(xs, 1.0)
    kk = k(x, d, x, d) + np.diag(k.noise_var(d))
    ks = k(xs, np.ones(15), x, d)
    np.testing.assert_allclose(mean, k.mean(1.0) + ks @ np.linalg.solve(kk, y - k.mean(d)), atol=1e-6)
    direct_var = k.diag(xs, np.ones(15)) - np.einsum("ij,ji->i", ks, np.linalg.solve(kk, ks.T))
    np.testing.assert_allclose(var, direct_var, atol=1e-6)


def test_duplicate_points_stay_stable():
    gp = MultiFidelityGP(_kernel(), 2)
    for _ in range(5):
        gp.add([0.5, 0.5], 0.0, 1.0)
        gp.add([0.5, 0.5], 1.0, 2.0)
    m, v = gp.posterior().mean_var(np.array([[0.5, 0.5]]), 1.0)
    assert np.isfinite(m).all() and np.isfinite(v).all()
    assert m[0] == pytest.approx(2.0, abs=0.05)


def test_pending_points_shrink_variance_and_keep_the_mean():
    x, d, y = _data(20)
    gp = MultiFidelityGP(_kernel(), 2)
    for xi, di, yi in zip(x, d, y):
        gp.add(xi, di, yi)
    px = np.array([[0.3, 0.7], [0.9, 0.1]])
    xs = np.vstack([px, [[0.31, 0.69]]])
    m0, v0 = gp.posterior().mean_var(xs, 1.0)
    m1, v1 = gp.posterior(px, np.array([1.0, 0.0])).mean_var(xs, 1.0)
    np.testing.assert_allclose(m1, m0)
    assert np.all(v1 < v0)
    assert v1[0] < 0.01 * v0[0]  # a pending real point leaves (almost) no real variance there


def _gp_to_fit() -> tuple[MultiFidelityGP, MultiFidelityKernel]:
    """40 two-fidelity points and a prior kernel far from them (lengthscale 0.05, σ_sim 5, σ_ε 3)."""
    x, d, y = _data(40, seed=3)
    prior = MultiFidelityKernel.build(2, 0.05, 0.25, 5.0, 3.0, 0.0, 0.0, 0.01, 0.05)
    gp = MultiFidelityGP(prior, 2)
    for xi, di, yi in zip(x, d, y):
        gp.add(xi, di, yi)
    return gp, prior


def test_type_ii_fit_improves_the_marginal_likelihood():
    gp, prior = _gp_to_fit()
    fitted = fit_hyperparameters(gp, prior)
    assert gp.neg_log_marginal_likelihood(fitted) < gp.neg_log_marginal_likelihood(prior) - 1.0


def test_a_fit_of_the_lengthscales_keeps_the_error_std_as_configured():
    gp, prior = _gp_to_fit()
    both, lengthscales = fit_hyperparameters(gp, prior), fit_hyperparameters(gp, prior, fit_error_std=False)
    assert abs(both.k_err.sigma - 3.0) > 0.1  # the full fit moves σ_ε on these data ...
    assert lengthscales.k_err.sigma == pytest.approx(3.0, rel=1e-12)  # ... this one does not
    assert not np.allclose(lengthscales.k_sim.lengthscales, prior.k_sim.lengthscales)
    assert gp.neg_log_marginal_likelihood(lengthscales) < gp.neg_log_marginal_likelihood(prior) - 1.0
