"""The ask/tell facade: pending, determinism and replay, refusals, falls, fidelity choice, recommend."""
import math

import numpy as np
import pytest

from simreal.optimizer import MultiFidelityEntropySearch, NoFeasiblePoint, Suggestion
from simreal.workers.function.functions import FUNCTIONS

BRANIN = FUNCTIONS["branin"]
MODEL = dict(lengthscale_fraction=0.25, sigma_sim=400.0, sigma_error=400.0, mean_sim=200.0,
             mean_error=-250.0, noise_sim=0.1, noise_error=0.1, n_starts=64)


def _opt(seed=0, **kw):
    return MultiFidelityEntropySearch(BRANIN.bounds, {"sim": 1.0, "real": 5.0}, seed, **dict(MODEL, **kw))


def _tells(n=8, seed=0):
    rng = np.random.default_rng(seed)
    lo, hi = np.array(BRANIN.bounds).T
    out = []
    for i in range(n):
        x = lo + rng.uniform(size=2) * (hi - lo)
        fid = "real" if i % 4 == 0 else "sim"
        out.append((x, fid, float(BRANIN(x, fid))))
    return out


def test_ask_returns_a_suggestion_inside_the_bounds_with_per_fidelity_gains():
    opt = _opt()
    for x, f, y in _tells():
        opt.tell(x, f, y)
    s = opt.ask()
    assert isinstance(s, Suggestion)
    lo, hi = np.array(BRANIN.bounds).T
    assert np.all(s.x >= lo) and np.all(s.x <= hi)
    assert set(s.gains) == {"sim", "real"} and set(s.raw_gains) == {"sim", "real"}
    assert s.gains[s.fidelity] == max(s.gains.values())  # argmax of ΔH/w over fidelities
    assert s.gain_per_cost == pytest.approx(s.gain / opt.costs[s.fidelity])
    assert s.gains["real"] == pytest.approx(s.raw_gains["real"] / 5.0)
    assert s.gain > 0


def test_two_asks_without_a_tell_return_different_points():
    opt = _opt()
    for x, f, y in _tells():
        opt.tell(x, f, y)
    a = opt.ask(fidelity="sim")
    b = opt.ask(fidelity="sim")
    assert len(opt.pending) == 2
    assert np.linalg.norm((a.x - b.x) / (np.array(BRANIN.bounds)[:, 1] - np.array(BRANIN.bounds)[:, 0])) > 0.02
    opt.tell(a.x, "sim", float(BRANIN(a.x, "sim")))
    assert len(opt.pending) == 1
    opt.forget_pending(b.x, "sim")
    assert opt.pending == []
    with pytest.raises(KeyError):
        opt.forget_pending(b.x, "sim")


def test_add_pending_conditions_the_next_ask():
    opt = _opt()
    for x, f, y in _tells():
        opt.tell(x, f, y)
    first = opt.ask(fidelity="real")
    opt.forget_pending(first.x, "real")
    again = opt.ask(fidelity="real")  # without pending: the same state and seed give the same point
    np.testing.assert_allclose(again.x, first.x)
    opt.forget_pending(again.x, "real")
    opt.add_pending(first.x, "real")
    other = opt.ask(fidelity="real")
    assert not np.allclose(other.x, first.x)


def test_same_seed_and_tells_give_the_same_asks_and_replay_restores_state():
    tells = _tells(10)
    a, b = _opt(seed=3), _opt(seed=3)
    for x, f, y in tells:
        a.tell(x, f, y)
    s1 = a.ask()
    for x, f, y in tells:  # a fresh instance replaying the same tells (restart from a ledger)
        b.tell(x, f, y)
    s2 = b.ask()
    np.testing.assert_array_equal(s1.x, s2.x)
    assert s1.fidelity == s2.fidelity and s1.gain == s2.gain
    c = _opt(seed=4)
    for x, f, y in tells:
        c.tell(x, f, y)
    assert not np.array_equal(c.ask().x, s1.x)


@pytest.mark.parametrize("y", [math.nan, math.inf, -math.inf, "1.0", None, True, 1.1e15, -1e300])
def test_tell_refuses_bad_values_and_loses_nothing(y):
    opt = _opt()
    opt.tell([0.0, 5.0], "sim", 1.0)
    with pytest.raises(ValueError):
        opt.tell([0.0, 5.0], "sim", y)
    assert len(opt.told) == 1 and len(opt.gp) == 1


def test_a_cost_at_the_bound_is_told_and_the_next_ask_is_inside_the_bounds():
    opt = _opt()
    for x, fid, y in _tells(6):
        opt.tell(x, fid, y)
    opt.tell([0.0, 5.0], "real", -1e15)
    s = opt.ask()
    lo, hi = np.array(BRANIN.bounds).T
    assert np.all((lo <= s.x) & (s.x <= hi)) and np.isfinite(s.gain)
    assert np.isfinite(opt.recommend()[1])


@pytest.mark.parametrize("x", [[11.0, 5.0], [0.0, -0.1], [math.nan, 1.0], [0.0], [0.0, 1.0, 2.0], "ab"])
def test_tell_refuses_points_outside_the_bounds_or_malformed(x):
    opt = _opt()
    with pytest.raises(ValueError):
        opt.tell(x, "real", 1.0)
    assert len(opt.told) == 0


@pytest.mark.parametrize("fidelity", ["robot", "", None, 1])
def test_tell_refuses_unknown_fidelities(fidelity):
    opt = _opt()
    with pytest.raises(ValueError, match="unknown fidelity"):
        opt.tell([0.0, 5.0], fidelity, 1.0)
    with pytest.raises(ValueError, match="unknown fidelity"):
        opt.add_pending([0.0, 5.0], fidelity)
    assert opt.told == [] and opt.pending == []


@pytest.mark.parametrize("fidelity", ["robot", "", 1])
def test_ask_refuses_unknown_fidelities(fidelity):
    with pytest.raises(ValueError, match="unknown fidelity"):
        _opt().ask(fidelity=fidelity)
    real_only = MultiFidelityEntropySearch([(0.0, 1.0)], {"real": 1.0})
    with pytest.raises(ValueError, match="unknown fidelity"):
        real_only.ask(fidelity="sim")


def test_constructor_refuses_bad_configuration():
    with pytest.raises(ValueError):
        MultiFidelityEntropySearch([(1.0, 0.0)])
    with pytest.raises(ValueError):
        MultiFidelityEntropySearch([(0.0, 1.0)], {"sim": 1.0})
    with pytest.raises(ValueError):
        MultiFidelityEntropySearch([(0.0, 1.0)], {"sim": -1.0, "real": 5.0})
    with pytest.raises(ValueError):
        MultiFidelityEntropySearch([(0.0, 1.0)], {"lab": 1.0, "real": 5.0})
    with pytest.raises(ValueError):
        MultiFidelityEntropySearch([(0.0, 1.0)], hyperparameters="learned")


def test_fell_is_recorded_and_fall_probability_rises_near_falls():
    opt = _opt()
    rng = np.random.default_rng(0)
    lo, hi = np.array(BRANIN.bounds).T
    for _ in range(30):
        x = lo + rng.uniform(size=2) * (hi - lo)
        fell = bool(x[0] > 5.0)  # everything right of x1 = 5 falls
        fid = "real" if rng.uniform() < 0.3 else "sim"
        opt.tell(x, fid, 100.0 if fell else float(BRANIN(x, fid)), fell=fell)
    assert any(t.fell for t in opt.told) and not all(t.fell for t in opt.told)
    p = opt.fall_probability([[8.0, 7.0], [-3.0, 7.0]])
    assert p[0] > 0.5 > 0.2 > p[1]
    s = opt.ask(fidelity="real", max_fall_probability=0.2)
    assert opt.fall_probability(s.x)[0] <= 0.2
    with pytest.raises(NoFeasiblePoint):
        opt.ask(fidelity="real", max_fall_probability=0.0)


def test_recommend_finds_the_minimum_of_the_posterior_mean_of_the_real_cost():
    opt = MultiFidelityEntropySearch([(0.0, 1.0)], {"sim": 1.0, "real": 5.0}, 0, lengthscale_fraction=0.15,
                                     sigma_sim=5.0, sigma_error=4.0, mean_sim=5.0, mean_error=-4.0,
                                     noise_sim=0.01, noise_error=0.01)
    f = FUNCTIONS["forrester"]
    for x in np.linspace(0, 1, 15):
        opt.tell([x], "real", float(f(np.array([x]), "real")))
    x, mean, std = opt.recommend()
    assert x[0] == pytest.approx(0.757249, abs=0.01)
    assert mean == pytest.approx(-6.02074, abs=0.1) and 0.0 <= std < 0.5


def test_history_termination_and_should_stop():
    opt = _opt(min_iterations=2, max_iterations=6, termination_threshold=1e-12)
    for x, f, y in _tells(4):
        opt.tell(x, f, y)
    assert not opt.should_stop()
    s = opt.ask()
    opt.tell(s.x, s.fidelity, float(BRANIN(s.x, s.fidelity)))
    h = opt.history[-1]
    assert h["fidelity"] == s.fidelity and h["y"] == pytest.approx(float(BRANIN(s.x, s.fidelity)))
    assert h["delta_h"] == s.gain and h["entropy"] == s.entropy and h["filtered"] == pytest.approx(s.gain)
    assert not opt.should_stop()  # 5 tells < max 6 and ΔH above the (tiny) threshold
    opt.tell([0.0, 0.0], "sim", 1.0)
    assert opt.should_stop()  # the backstop


def test_should_stop_waits_for_min_real_trials():
    # a threshold every ΔH is below: without the floor the criterion would stop at the first check
    opt = _opt(min_iterations=0, max_iterations=50, termination_threshold=1e9, min_real_trials=2)
    for x, f, y in _tells(4):
        if f == "sim":
            opt.tell(x, f, y)
    s = opt.ask(fidelity="sim")
    opt.tell(s.x, "sim", float(BRANIN(s.x, "sim")))
    assert not opt.should_stop()
    for k in range(2):
        s = opt.ask(fidelity="real")
        assert not opt.should_stop()  # 0, then 1 real trial told
        opt.tell(s.x, "real", float(BRANIN(s.x, "real")))
    assert opt.should_stop()


def test_hyperparameters_fit_refits_every_few_tells_and_keeps_asking():
    opt = _opt(hyperparameters="fit", refit_every=5, sigma_sim=5.0, sigma_error=5.0)
    for x, f, y in _tells(9):
        opt.tell(x, f, y)
    first = opt.gp.kernel
    assert first is not opt.prior_kernel  # refitted at the 5th tell
    assert first.k_sim.sigma > 5.0  # Branin's values span hundreds: the fit raises the signal std
    opt.tell([0.0, 0.0], "sim", float(BRANIN(np.array([0.0, 0.0]), "sim")))  # 10th tell: refit again
    assert opt.gp.kernel is not first
    s = opt.ask()
    assert np.isfinite(s.gain)


def test_fit_lengthscales_refits_and_keeps_the_configured_error_std():
    opt = _opt(hyperparameters="fit_lengthscales", refit_every=5, sigma_sim=5.0, sigma_error=5.0)
    for x, f, y in _tells(5):
        opt.tell(x, f, y)
    assert opt.gp.kernel is not opt.prior_kernel
    assert opt.gp.kernel.k_sim.sigma > 5.0
    assert opt.gp.kernel.k_err.sigma == pytest.approx(5.0, rel=1e-12)
    with pytest.raises(ValueError, match="fit_lengthscales"):
        _opt(hyperparameters="learned")


def test_withdraw_undoes_an_ask_that_is_not_run():
    opt = _opt()
    for x, f, y in _tells():
        opt.tell(x, f, y)
    kept = opt.ask(fidelity="sim")
    dropped = opt.ask(fidelity="real")
    assert len(opt.pending) == 2 and len(opt.history) == 2 and len(opt.termination.values) == 2
    opt.withdraw(dropped)
    assert [f for _, f in opt.pending] == ["sim"]
    assert [h["decision"] for h in opt.history] == [kept.decision]
    assert opt.termination.values == [kept.gain]
    again = opt.ask(fidelity="real")  # the same state as before the withdrawn ask: the same point
    np.testing.assert_allclose(again.x, dropped.x)


def test_cold_start_asks_from_the_prior_and_recommend_needs_no_data():
    opt = _opt()
    s = opt.ask()
    assert np.isfinite(s.gain) and s.gain > 0 and s.fidelity in ("sim", "real")
    x, mean, std = opt.recommend()
    assert mean == pytest.approx(200.0 - 250.0) and std == pytest.approx(np.hypot(400.0, 400.0), rel=1e-6)
    real_only = MultiFidelityEntropySearch([(0.0, 1.0)], {"real": 1.0}, n_starts=32)
    assert real_only.ask().fidelity == "real"


def test_available_runs_the_best_available_point_but_records_the_choice_for_the_stopping_rule():
    # Two optimizers with the same tells make the same decision; one of them may not run the fidelity
    # the comparison picks (a spent budget) and must get the other fidelity's best point instead, while
    # its entropy criterion records the ΔH of what the comparison picked, as the free ask does.
    free_opt, limited = _opt(), _opt()
    for x, f, y in _tells():
        free_opt.tell(x, f, y)
        limited.tell(x, f, y)
    free = free_opt.ask()
    other = "sim" if free.fidelity == "real" else "real"
    s = limited.ask(available=(other,))
    assert s.fidelity == other and s.choice == free.fidelity == free.choice
    np.testing.assert_allclose(s.x, free.candidates[other])
    assert s.gain == pytest.approx(free.raw_gains[other]) and s.stop_value == pytest.approx(free.gain)
    assert s.gain != pytest.approx(s.stop_value)
    assert limited.termination.values == [pytest.approx(free.gain)] == free_opt.termination.values
    assert limited.history[-1]["fidelity"] == other and limited.history[-1]["choice"] == free.fidelity
    assert [f for _, f in limited.pending] == [other]
    limited.tell(s.x, other, float(BRANIN(s.x, other)))
    assert limited.pending == []
    # a suggestion that could run its choice carries it as both
    assert free.choice == free.fidelity and free.stop_value == free.gain


def test_available_refuses_fidelities_it_cannot_offer_and_an_infeasible_runnable_one():
    opt = _opt()
    with pytest.raises(ValueError, match="none of the available"):
        opt.ask(fidelity="sim", available=("real",))
    with pytest.raises(ValueError, match="unknown fidelity"):
        opt.ask(available=("robot",))
    rng = np.random.default_rng(0)
    lo, hi = np.array(BRANIN.bounds).T
    for _ in range(20):
        x = lo + rng.uniform(size=2) * (hi - lo)
        opt.tell(x, "real", 100.0, fell=True)  # the robot falls everywhere: no real point passes a gate of 0
    with pytest.raises(NoFeasiblePoint):
        opt.ask(available=("real",), max_fall_probability=0.0)
    assert opt.pending == [] and opt.termination.values == []
    assert opt.ask(max_fall_probability=0.0).fidelity == "sim"  # the sim could still run
