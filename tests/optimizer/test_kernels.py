"""Kernel identities of the multi-fidelity RQ kernel and the GP built on it."""
import numpy as np
import pytest

from simreal.optimizer.gp import MultiFidelityGP
from simreal.optimizer.kernels import MultiFidelityKernel, RationalQuadratic


def _kernel(**kw):
    base = dict(lengthscale_fraction=[0.2, 0.3], alpha=0.25, sigma_sim=2.0, sigma_error=1.5,
                mean_sim=3.0, mean_error=-1.0, noise_sim=0.01, noise_error=0.05)
    base.update(kw)
    return MultiFidelityKernel.build(2, **base)


def test_rq_matches_hand_computation():
    k = RationalQuadratic(sigma=2.0, alpha=0.5, lengthscales=np.array([0.5, 2.0]))
    a, b = np.array([[0.0, 0.0]]), np.array([[1.0, 2.0]])
    r2 = (1.0 / 0.5) ** 2 + (2.0 / 2.0) ** 2  # 5
    assert k(a, b)[0, 0] == pytest.approx(4.0 * (1 + r2 / (2 * 0.5)) ** -0.5)
    assert k(a, a)[0, 0] == pytest.approx(4.0)


def test_multi_fidelity_kernel_is_k_sim_plus_delta_delta_k_eps():
    k = _kernel()
    rng = np.random.default_rng(0)
    x = rng.uniform(size=(5, 2))
    d = np.array([0, 1, 1, 0, 1.0])
    full = k(x, d, x, d)
    ks, ke = k.k_sim(x, x), k.k_err(x, x)
    np.testing.assert_allclose(full, ks + np.outer(d, d) * ke)
    assert np.all(np.linalg.eigvalsh(full + 1e-9 * np.eye(5)) > 0)


def test_two_real_points_covary_more_than_sim_and_real_at_same_distance():
    k = _kernel()
    xa, xb = np.array([[0.2, 0.4]]), np.array([[0.35, 0.5]])
    real_real = k(xa, [1.0], xb, [1.0])[0, 0]
    sim_real = k(xa, [0.0], xb, [1.0])[0, 0]
    sim_sim = k(xa, [0.0], xb, [0.0])[0, 0]
    assert real_real > sim_real
    assert sim_real == pytest.approx(sim_sim)


def test_with_only_sim_data_real_mean_is_mu_sim_plus_mu_eps_plus_sim_fit():
    k = _kernel()
    rng = np.random.default_rng(1)
    gp = MultiFidelityGP(k, 2)
    x = rng.uniform(size=(8, 2))
    y = np.sin(4 * x[:, 0]) + x[:, 1] ** 2 + 3.0
    for xi, yi in zip(x, y):
        gp.add(xi, 0.0, yi)
    xs = rng.uniform(size=(20, 2))
    post = gp.posterior()
    m_real, _ = post.mean_var(xs, 1.0)
    # hand computation of the sim fit: k_sim(xs, X) (K_sim + σ²_n,sim I)⁻¹ (y − μ_sim)
    kxx = k.k_sim(x, x) + k.noise_sim**2 * np.eye(8)
    fit = k.k_sim(xs, x) @ np.linalg.solve(kxx, y - k.mean_sim)
    np.testing.assert_allclose(m_real, k.mean_sim + k.mean_err + fit, rtol=1e-6, atol=1e-6)
    m_sim, _ = post.mean_var(xs, 0.0)
    np.testing.assert_allclose(m_real - m_sim, k.mean_err, atol=1e-9)


def test_sim_observations_never_reduce_the_error_part_of_the_real_variance():
    k = _kernel()
    rng = np.random.default_rng(2)
    gp = MultiFidelityGP(k, 2)
    xs = rng.uniform(size=(50, 2))
    for x in rng.uniform(size=(60, 2)):  # dense sims: the sim part is known nearly everywhere
        gp.add(x, 0.0, float(np.cos(3 * x).sum()))
        _, var_real = gp.posterior().mean_var(xs, 1.0)
        assert np.all(var_real >= k.k_err.sigma**2 * (1 - 1e-9))
    _, var_sim = gp.posterior().mean_var(xs, 0.0)
    assert np.median(var_sim) < 0.05 * k.k_sim.sigma**2  # ... while the sim variance did shrink


def test_build_refuses_bad_hyperparameters():
    with pytest.raises(ValueError):
        _kernel(lengthscale_fraction=0.0)
    with pytest.raises(ValueError):
        _kernel(alpha=-1.0)
    with pytest.raises(ValueError):
        _kernel(noise_sim=-0.1)
