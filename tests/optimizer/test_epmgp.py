"""EP p_min against Monte Carlo and exact orthant probabilities; its derivatives by finite differences."""
import numpy as np
import pytest
from scipy.stats import multivariate_normal, norm

from simreal.optimizer.epmgp import joint_min, monte_carlo_pmin
from simreal.optimizer.gp import MultiFidelityGP
from simreal.optimizer.kernels import MultiFidelityKernel
from simreal.optimizer.representers import log_expected_improvement, sample_representers


def _gp_posterior_on_representers(n_rep=50, seed=0):
    """A realistic case: representers ∝ EI of a 2D multi-fidelity posterior with a few points."""
    rng = np.random.default_rng(seed)
    k = MultiFidelityKernel.build(2, 0.2, 0.25, 1.0, 0.5, 0.0, 0.0, 0.01, 0.05)
    gp = MultiFidelityGP(k, 2)
    for i, x in enumerate(rng.uniform(size=(12, 2))):
        d = float(i % 3 == 0)
        gp.add(x, d, float(np.sin(4 * x[0]) + np.cos(3 * x[1]) + 0.3 * d * x[0]))
    post = gp.posterior()
    eta = float(post.mean_var(gp.x, 1.0)[0].min())
    z, _ = sample_representers(lambda u: log_expected_improvement(*post.mean_var(u, 1.0), eta), 2, n_rep, rng)
    mu, sigma, _ = post.joint(z, 1.0)
    return mu, sigma + 1e-10 * np.eye(n_rep)


@pytest.mark.parametrize("seed", [0, 1])
def test_ep_pmin_matches_monte_carlo_within_0_02(seed):
    mu, sigma = _gp_posterior_on_representers(50, seed)
    ep = np.exp(joint_min(mu, sigma).logp)
    mc = monte_carlo_pmin(mu, sigma, 200_000, np.random.default_rng(100 + seed))
    assert ep.sum() == pytest.approx(1.0)
    assert np.max(np.abs(ep - mc)) <= 0.02


def test_two_representers_are_exact():
    mu, sigma = np.array([0.3, -0.2]), np.array([[1.0, 0.3], [0.3, 0.5]])
    r = joint_min(mu, sigma)
    p0 = norm.cdf(-(mu[0] - mu[1]) / np.sqrt(1.0 + 0.5 - 0.6))
    np.testing.assert_allclose(np.exp(r.log_z), [p0, 1 - p0], atol=1e-10)


def test_three_representers_close_to_exact_orthant_probabilities():
    rng = np.random.default_rng(1)
    a = rng.normal(size=(3, 3))
    sigma, mu = a @ a.T + 0.1 * np.eye(3), 0.3 * rng.normal(size=3)
    r = joint_min(mu, sigma)
    for k in range(3):
        others = [j for j in range(3) if j != k]
        ak = np.zeros((2, 3))
        ak[range(2), others] = 1.0
        ak[:, k] = -1.0
        exact = multivariate_normal(mean=-(ak @ mu), cov=ak @ sigma @ ak.T).cdf(np.zeros(2))
        assert np.exp(r.log_z[k]) == pytest.approx(exact, abs=0.015)


def test_derivatives_match_finite_differences_of_ep():
    rng = np.random.default_rng(3)
    n = 6
    x = np.sort(rng.uniform(size=n))
    sigma = np.exp(-0.5 * (x[:, None] - x[None, :]) ** 2 / 0.3**2) + 0.05 * np.eye(n)
    mu = 0.3 * rng.normal(size=n)
    r = joint_min(mu, sigma, tol=1e-12, max_sweeps=500, with_hessian=True)
    h = 1e-5
    fd = np.zeros((n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        up = joint_min(mu + e, sigma, tol=1e-12, max_sweeps=500).log_z
        dn = joint_min(mu - e, sigma, tol=1e-12, max_sweeps=500).log_z
        fd[:, j] = (up - dn) / (2 * h)
    np.testing.assert_allclose(r.dlogp_dmu, fd, atol=2e-4, rtol=1e-3)
    # second derivative: EP's Hm = −(S + T⁻¹)⁻¹ holds the sites fixed, so it approximates the total
    # derivative of the gradient (the gradient itself is exact at the fixed point, as asserted above)
    hess = r.d2logp_dmu2()
    fd2 = np.zeros((n, n, n))
    for j in range(n):
        e = np.zeros(n)
        e[j] = h
        up = joint_min(mu + e, sigma, tol=1e-12, max_sweeps=500).dlogp_dmu
        dn = joint_min(mu - e, sigma, tol=1e-12, max_sweeps=500).dlogp_dmu
        fd2[:, :, j] = (up - dn) / (2 * h)
    rel = np.linalg.norm(hess - fd2) / np.linalg.norm(fd2)
    print("relative Frobenius error of Hm", rel)
    assert rel < 0.1
    assert np.all(np.linalg.eigvalsh(r.hess_u) <= 1e-10)  # log Z is concave in M


def test_impossible_representer_gets_floor_log_probability():
    mu = np.array([0.0, 0.0, 100.0])
    sigma = np.eye(3) * 1e-4
    r = joint_min(mu, sigma)
    assert r.logp[2] < -50
    assert np.isfinite(r.logp).all()
    assert np.exp(r.logp[:2]).sum() == pytest.approx(1.0, abs=1e-9)


def test_bunched_representers_stay_finite_and_accurate():
    """Representers piled up at the minimum (as EI puts them late in a run): Σ singular to rounding."""
    from simreal.optimizer.entropy_search import _psd

    rng = np.random.default_rng(7)
    x = np.concatenate([0.757 + 1e-4 * rng.standard_normal(30), rng.uniform(size=20)])
    sigma = 0.02 * (1 + (x[:, None] - x[None, :]) ** 2 / (2 * 2.0 * 0.12**2)) ** -2.0
    mu = -6.0 + 40.0 * (x - 0.757) ** 2
    sigma = _psd(sigma - 1e-12 * np.eye(50))  # the slightly indefinite Σ a posterior delivers
    r = joint_min(mu, sigma)  # no floating-point warnings (pytest turns them into errors)
    assert np.all(np.isfinite(r.logp)) and np.all(np.isfinite(r.dlogp_dmu))
    p = np.exp(r.logp)
    assert p.sum() == pytest.approx(1.0)
    mc = monte_carlo_pmin(mu, sigma, 200_000, np.random.default_rng(8))
    # EP on nearly collinear constraints is less exact than on a typical posterior (measured max
    # |Δp| = 0.069 here vs <= 0.01 in the test above) but keeps the order of the likely minimizers
    np.testing.assert_array_equal(np.argsort(-p)[:3], np.argsort(-mc)[:3])
    assert np.max(np.abs(p - mc)) <= 0.1
