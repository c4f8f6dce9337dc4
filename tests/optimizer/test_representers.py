"""log EI and the sampling of representers from u ∝ EI."""
import numpy as np
from scipy.stats import norm

from simreal.optimizer.representers import log_h, sample_representers


def test_log_h_matches_the_direct_formula_and_stays_finite_in_the_tail():
    z = np.linspace(-8, 8, 161)
    direct = np.log(z * norm.cdf(z) + norm.pdf(z))
    np.testing.assert_allclose(log_h(z), direct, rtol=1e-9, atol=1e-9)
    far = log_h(np.array([-24.9, -25.1, -40.0, -1e3]))
    assert np.all(np.isfinite(far)) and np.all(np.diff(far) < 0)
    # both branches agree with the tail series h(z) = φ(z)/z² (1 − 3/z² + 15/z⁴ − …) near the switch
    for t in (24.9, 25.1):
        series = norm.logpdf(t) - 2 * np.log(t) + np.log(1 - 3 / t**2 + 15 / t**4)
        assert abs(log_h(np.array([-t]))[0] - series) < 0.01


def test_representers_concentrate_where_the_measure_is_high():
    rng = np.random.default_rng(0)

    def log_measure(x):  # a bump at (0.8, 0.2)
        return -0.5 * ((x - np.array([0.8, 0.2])) ** 2).sum(1) / 0.05**2

    z, lz = sample_representers(log_measure, 2, 50, rng)
    assert z.shape == (50, 2) and np.all((z >= 0) & (z <= 1))
    np.testing.assert_allclose(lz, log_measure(z))
    assert np.median(np.linalg.norm(z - [0.8, 0.2], axis=1)) < 0.12
    assert len(np.unique(np.round(z, 6), axis=0)) > 40  # the Metropolis moves break resampling ties
