"""ΔH by the innovation lookahead against a brute-force Monte Carlo lookahead, for both fidelities."""
import numpy as np
from scipy.special import ndtri
from scipy.stats import spearmanr

from simreal.optimizer.entropy_search import EntropySearch
from simreal.optimizer.gp import MultiFidelityGP
from simreal.optimizer.kernels import MultiFidelityKernel
from simreal.workers.function.functions import FUNCTIONS

F = FUNCTIONS["forrester"]
KERNEL = MultiFidelityKernel.build(1, 0.15, 0.25, 5.0, 4.0, 5.0, -4.0, 0.05, 0.3)


def _gp(data):
    gp = MultiFidelityGP(KERNEL, 1)
    for x, d, y in data:
        gp.add([x], d, y)
    return gp


def _data():
    rng = np.random.default_rng(0)
    data = [(x, 0.0, float(F(np.array([x]), "sim"))) for x in rng.uniform(size=6)]
    data += [(x, 1.0, float(F(np.array([x]), "real"))) for x in rng.uniform(size=2)]
    return data


def test_lookahead_ranks_candidates_like_brute_force_monte_carlo():
    data = _data()
    post = _gp(data).posterior()
    es = EntropySearch(post, np.random.default_rng(1), n_representers=30, n_innovations=100)
    cands = np.linspace(0.03, 0.97, 10)
    look = es.delta_h(cands[:, None])
    q = ndtri((np.arange(20) + 0.5) / 20)  # stratified innovations for the brute force
    for j, d in enumerate((0.0, 1.0)):
        brute = []
        for c in cands:
            m, v = post.mean_var(np.array([[c]]), d)
            sd = np.sqrt(v[0] + KERNEL.noise_var(d))
            hs = []
            for w in q:  # sample y, update the GP, recompute p_min by EP on the same representers
                mu, sig, _ = _gp(data + [(c, d, float(m[0] + sd * w))]).posterior().joint(es.z, 1.0)
                hs.append(es.entropy_after(mu, sig + 1e-10 * np.trace(sig) / len(sig) * np.eye(len(sig))))
            brute.append(es.entropy - np.mean(hs))
        rho = spearmanr(look[:, j], brute).statistic
        assert rho >= 0.9, (d, rho, look[:, j], brute)


def test_real_trials_inform_more_than_sims_and_known_sims_inform_nothing():
    rng = np.random.default_rng(2)
    data = [(x, 0.0, float(F(np.array([x]), "sim"))) for x in np.linspace(0, 1, 40)]
    data += [(x, 1.0, float(F(np.array([x]), "real"))) for x in rng.uniform(size=2)]
    es = EntropySearch(_gp(data).posterior(), np.random.default_rng(3), 50, 100)
    dh = es.delta_h(np.linspace(0, 1, 50)[:, None])
    assert dh[:, 0].max() < 0.05 * dh[:, 1].max()  # the sim part is known: ΔH(x, sim) → 0
    assert dh[:, 1].max() > 0.0


def test_pending_point_lowers_the_gain_nearby():
    data = _data()
    gp = _gp(data)
    es0 = EntropySearch(gp.posterior(), np.random.default_rng(4), 50, 100)
    xs = np.linspace(0, 1, 101)[:, None]
    best = xs[np.argmax(es0.delta_h(xs, (1.0,))[:, 0])]
    es1 = EntropySearch(gp.posterior(best[None, :], np.array([1.0])), np.random.default_rng(4), 50, 100)
    assert es1.delta_h(best[None, :], (1.0,))[0, 0] < 0.2 * es0.delta_h(best[None, :], (1.0,))[0, 0]


def test_entropy_is_finite_without_data():
    es = EntropySearch(_gp([]).posterior(), np.random.default_rng(0), 20, 50)
    assert np.isfinite(es.entropy)
    assert np.all(np.isfinite(es.delta_h(np.linspace(0, 1, 7)[:, None])))


def test_a_cost_beyond_the_float32_range_of_the_slopes_leaves_every_gain_finite():
    # A cost of 1e20 among costs of order 1 gave slopes s ≈ 1e19 in the lookahead, s² = inf in float32, ΔH = NaN
    # at every candidate: no candidate had a finite gain.
    data = _data()
    data[2] = (data[2][0], data[2][1], 1e20)
    es = EntropySearch(_gp(data).posterior(), np.random.default_rng(1), n_representers=30, n_innovations=100)
    dh = es.delta_h(np.linspace(0.03, 0.97, 10)[:, None])
    assert np.all(np.isfinite(dh)), dh  # ≈ 0: the posterior has p_min on one representer whatever comes
