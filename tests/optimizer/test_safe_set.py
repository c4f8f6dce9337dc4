"""The real robot's safe set: S = {μ_real + βσ_real ≤ J_safe, within r of an anchor} ∪ S₀."""
import numpy as np
import pytest

from simreal.optimizer import MultiFidelityEntropySearch, NoFeasiblePoint
from simreal.optimizer.safety import SafeRealRegion

MODEL = dict(lengthscale_fraction=0.25, sigma_sim=20.0, sigma_error=15.0, mean_sim=40.0, mean_error=0.0,
             noise_sim=0.5, noise_error=1.0, n_starts=64, n_representers=30, n_innovations=50)
LIMIT = 45.0  # J_safe: the walks that matter cost less, every fall 100


def f_sim(x: float) -> float:
    """The simulator likes large gains: its optimum is at 0.8."""
    return 20.0 + 60.0 * (x - 0.8) ** 2


def f_real(x: float) -> tuple[float, bool]:
    """The robot agrees up to 0.4; beyond, its cost rises (it starts to oscillate) and beyond 0.7 it falls."""
    if x > 0.7:
        return 100.0, True
    return f_sim(x) + 250.0 * max(0.0, x - 0.4) ** 2 + 8.0 * max(0.0, 0.4 - x), False


def _opt(**kw):
    options = dict(MODEL, safe_cost_limit=LIMIT, safe_confidence=2.0, safe_starts=[[0.35]], safe_step=0.15)
    options.update(kw)
    return MultiFidelityEntropySearch([(0.0, 1.0)], {"sim": 1.0, "real": 5.0}, 0, **options)


def _tell_sims(opt, n=12):
    for x in np.linspace(0.0, 1.0, n):
        opt.tell([x], "sim", f_sim(x))


def test_the_first_real_trial_is_the_safe_start():
    opt = _opt()
    _tell_sims(opt)
    s = opt.ask(fidelity="real")
    assert s.fidelity == "real" and s.x[0] == pytest.approx(0.35)
    # the simulator's optimum is no candidate yet: more than a step from the safe start
    assert not opt.safety.contains(opt.gp.posterior(), np.array([[0.8]]), None)[0]


def test_without_a_safe_start_the_robot_waits_for_evidence():
    opt = _opt(safe_starts=None)
    _tell_sims(opt)
    with pytest.raises(NoFeasiblePoint, match="safe set"):
        opt.ask(fidelity="real")
    assert opt.ask().fidelity == "sim"  # an ask over both fidelities still gives a simulation


def test_real_asks_stay_inside_the_safe_set_and_the_set_grows_from_walks_that_stood():
    opt = _opt()
    _tell_sims(opt)
    stood, asked = [0.35], []
    for _ in range(8):
        s = opt.ask(fidelity="real")
        x = float(s.x[0])
        on_seed = abs(x - 0.35) < 1e-9
        assert on_seed or opt.real_cost_bound([[x]])[0] <= LIMIT + 1e-9
        assert min(abs(x - a) for a in stood) <= 0.15 + 1e-9  # one step from the seed or a walk that stood
        y, fell = f_real(x)
        opt.tell([x], "real", y, fell=fell)
        asked.append(x)
        if not fell:
            stood.append(x)
    assert max(asked) > 0.35 + 0.15  # the set grew beyond the first step


def test_safe_set_settings_are_checked():
    with pytest.raises(ValueError, match="need safe_cost_limit"):
        MultiFidelityEntropySearch([(0.0, 1.0)], {"sim": 1.0, "real": 5.0}, safe_starts=[[0.5]])
    with pytest.raises(ValueError, match="outside the bounds"):
        _opt(safe_starts=[[1.5]])
    with pytest.raises(ValueError, match="step"):
        SafeRealRegion(50.0, 2.0, np.zeros((0, 1)), step=0.0)
    with pytest.raises(ValueError, match="β"):
        SafeRealRegion(50.0, -1.0)
    with pytest.raises(ValueError, match="no safe set"):
        MultiFidelityEntropySearch([(0.0, 1.0)], {"sim": 1.0, "real": 5.0}).real_cost_bound([[0.5]])


def test_the_recommendation_stays_inside_the_safe_set():
    """The simulator's optimum (0.8) is where the model's mean is lowest, but the robot has only walked
    near the safe start: the recommendation is inside the set, not at 0.8; without a safe set it is."""
    def prepared(**kw):
        opt = _opt(**kw)
        _tell_sims(opt)
        opt.tell([0.35], "real", f_real(0.35)[0])
        return opt

    x_safe = prepared().recommend()[0][0]
    x_free = prepared(safe_cost_limit=None, safe_starts=None, safe_step=None).recommend()[0][0]
    assert abs(x_safe - 0.35) <= 0.15 + 1e-6
    assert x_free > 0.6


def test_in_4d_the_safe_set_grows_past_the_safe_start():
    # A ball of radius 0.1 holds 0.05 % of the 4-cube: uniform starts alone never land in it, and the only
    # real candidate was S₀ again (the 4D scenario's MF-ES sent the robot 2 trials in 200 iterations).
    start = [0.3, 0.3, 0.3, 0.3]
    opt = MultiFidelityEntropySearch([(0.0, 1.0)] * 4, {"sim": 1.0, "real": 5.0}, 0, **dict(
        MODEL, safe_cost_limit=60.0, safe_confidence=2.0, safe_starts=[start], safe_step=0.1))
    rng = np.random.default_rng(0)
    for x in rng.uniform(size=(40, 4)):
        opt.tell(x, "sim", 20.0 + 40.0 * float(np.sum((x - 0.6) ** 2)))
    opt.tell(start, "real", 20.0 + 40.0 * 4 * 0.09 + 2.0)
    s = opt.ask(fidelity="real")
    step = float(np.linalg.norm(np.asarray(s.x) - start))
    assert 1e-6 < step <= 0.1 + 1e-9, s.x  # a new point, within the step of the walk that stood
    assert opt.real_cost_bound([s.x])[0] <= 60.0
    x, _, _ = opt.recommend()
    assert float(np.linalg.norm(np.asarray(x) - start)) <= 0.1 + 1e-9


def test_samples_near_the_anchors_lie_in_their_balls():
    region = SafeRealRegion(50.0, 2.0, seeds=np.array([[0.5, 0.5, 0.5]]), step=0.2)
    stood = np.array([[0.95, 0.95, 0.95]])
    u = region.sample_near(np.random.default_rng(1), stood, n=500)
    dist = np.sqrt(((u[:, None, :] - region.anchors(stood)[None]) ** 2).sum(-1)).min(1)
    assert u.shape == (500, 3) and np.all(dist <= 0.2 + 1e-12) and np.all((u >= 0) & (u <= 1))
    near_seed = np.linalg.norm(u - 0.5, axis=1) <= 0.2
    assert 150 < near_seed.sum() < 350  # both anchors are used
    # uniform in each ball, not in its radius: in 3D an eighth of a ball's samples lie within half its radius
    inner = np.linalg.norm(u[near_seed] - 0.5, axis=1) <= 0.1
    assert 0.05 < inner.mean() < 0.25, inner.mean()
    seeded_only = SafeRealRegion(50.0, 2.0, seeds=np.array([[0.5, 0.5, 0.5]]))
    assert len(seeded_only.sample_near(np.random.default_rng(1), stood)) == 0


def test_a_fall_gate_below_the_prior_lets_the_safe_start_walk_until_it_falls_there():
    """max_fall_probability below the fall prior p₀ (0.1) asks for evidence that a point does not fall:
    the safe start is declared to walk, so it is asked first; once the robot has fallen there, it is not."""
    opt = _opt(fall_prior_probability=0.1)
    _tell_sims(opt)
    assert opt.fall_probability([[0.35]])[0] > 0.05  # no real evidence at S₀ yet: above the gate
    s = opt.ask(fidelity="real", max_fall_probability=0.05)
    assert s.x[0] == pytest.approx(0.35)
    opt.withdraw(s)
    for _ in range(3):
        opt.tell([0.35], "real", 100.0, fell=True)
    assert opt.fall_probability([[0.35]])[0] > 0.1
    with pytest.raises(NoFeasiblePoint, match="fall probability"):
        opt.ask(fidelity="real", max_fall_probability=0.05)


def test_the_recommendation_keeps_to_the_fall_gate_when_given_one():
    """Falls in simulation around the walks' best region raise P(fall) there: the recommendation under
    the gate moves to gains whose fall probability passes it, at a higher predicted cost."""
    opt = _opt()
    _tell_sims(opt)
    for x, y in ((0.35, 30.0), (0.45, 26.0), (0.5, 22.0)):
        opt.tell([x], "real", y)
    for x in (0.48, 0.5, 0.52, 0.5, 0.55):
        opt.tell([x], "sim", f_sim(x), fell=True)
    free, mean_free, _ = opt.recommend()
    assert opt.fall_probability([free])[0] > 0.1
    gated, mean_gated, _ = opt.recommend(max_fall_probability=0.1)
    assert opt.fall_probability([gated])[0] <= 0.1 + 1e-9
    assert mean_gated > mean_free and abs(gated[0] - free[0]) > 0.1
    assert opt.recommend(max_fall_probability=1.0)[0] == pytest.approx(free)


def test_with_a_fall_cost_the_recommendation_prices_the_fall_probability():
    """The robot walked well at 0.35 and 0.55, and past 0.55, where μ_real is lowest, the simulation fell:
    the plain recommendation is at the safe set's edge there; with S_fall it is the minimizer of
    (1 − P_fall) μ_real + P_fall S_fall, back by the walk at 0.35 — worse on μ_real, far less likely to fall,
    and better in expectation."""
    def prepared(**kw):
        opt = _opt(**kw)
        _tell_sims(opt)
        for x, y in ((0.35, 24.0), (0.45, 27.0), (0.55, 22.0)):
            opt.tell([x], "real", y)
        for x in (0.55, 0.58, 0.6, 0.62, 0.65):
            opt.tell([x], "sim", f_sim(x), fell=True)
        return opt

    plain = prepared()
    x_plain, mu_plain, _ = plain.recommend()
    priced = prepared(recommend_fall_cost=100.0)
    x_priced, mu_priced, _ = priced.recommend()
    p_plain, p_priced = priced.fall_probability([x_plain, x_priced])
    assert p_priced < 0.5 * p_plain and mu_priced > mu_plain
    expected = lambda mu, p: (1.0 - p) * mu + p * 100.0  # noqa: E731
    assert expected(mu_priced, p_priced) < expected(mu_plain, p_plain)
    assert x_plain[0] > 0.6 and abs(x_priced[0] - 0.35) <= 0.1
    with pytest.raises(ValueError, match="fall cost"):
        _opt(recommend_fall_cost=-1.0)


def _walked(opt, xs):
    _tell_sims(opt)
    for x in xs:
        y, fell = f_real(x)
        opt.tell([x], "real", y, fell=fell)
    return opt


def test_with_an_anchor_margin_the_set_grows_only_from_walks_near_the_best():
    """Towards the robot's cliff (0.7) its walks get worse while the simulator still promises better: the
    walk at 0.62 cost ≈ 34 against ≈ 28 at 0.5. With m = 3 it is no anchor, so nothing beyond 0.5 + r
    is a candidate; without a margin the step reaches 0.77, past the cliff."""
    walks = [0.35, 0.5, 0.62]
    free, held = _walked(_opt(), walks), _walked(_opt(safe_anchor_margin=3.0), walks)
    post = held.gp.posterior()
    mu = post.mean_var(np.array([[0.5], [0.62]]), 1.0)[0]
    assert mu[1] > mu[0] + 3.0  # the premise: the model sees the walk at 0.62 as worse by more than m
    growing = held.safety.growing(post, held._stood())
    assert np.round(growing[:, 0], 6).tolist() == [0.5]  # 0.35 walked ≈ 32.6: only S₀ keeps it an anchor
    assert sorted(np.round(held.safety.anchors(growing)[:, 0], 6)) == [0.35, 0.5]
    beyond = np.array([[0.69], [0.74]])
    assert not held.safety.contains(post, beyond, growing).any()
    # the same walks without a margin: every walk that stood is an anchor, and the step from 0.62 covers
    # both points (the bound decides the rest)
    free_anchors = free.safety.anchors(free.safety.growing(free.gp.posterior(), free._stood()))
    assert free_anchors.shape == (4, 1)  # S₀ and the three walks
    assert np.all(np.min(np.abs(free_anchors[:, 0][:, None] - beyond[:, 0][None, :]), axis=0) <= 0.15)
    for _ in range(6):  # every next trial is within a step of S₀ or of a walk near the best at its ask
        anchors = held.safety.anchors(held.safety.growing(held.gp.posterior(), held._stood()))
        s = held.ask(fidelity="real")
        assert np.min(np.abs(anchors[:, 0] - s.x[0])) <= 0.15 + 1e-9, (s.x, anchors)
        y, fell = f_real(float(s.x[0]))
        held.tell(s.x, "real", y, fell=fell)


def test_anchor_margin_zero_keeps_the_best_walk_and_bad_margins_are_refused():
    opt = _walked(_opt(safe_anchor_margin=0.0), [0.35, 0.5, 0.62])
    growing = opt.safety.growing(opt.gp.posterior(), opt._stood())
    assert len(growing) >= 1 and np.all(np.abs(growing[:, 0] - 0.5) < 0.2)  # the best walk is kept
    for bad in (-1.0, float("nan"), float("inf")):
        with pytest.raises(ValueError, match="anchor margin"):
            SafeRealRegion(50.0, 2.0, np.zeros((0, 1)), step=0.1, anchor_margin=bad)


def test_without_a_safe_set_the_recommendation_still_keeps_to_the_fall_gate():
    """Before, a study without a safe set (no safety.max_real_cost) had its recommendation over the whole
    box whatever the gate: gains where the simulation fell, which the robot would never have been sent."""
    opt = MultiFidelityEntropySearch([(0.0, 1.0)], {"sim": 1.0, "real": 5.0}, 0, **MODEL)
    _tell_sims(opt)
    for x, y in ((0.35, 30.0), (0.45, 26.0), (0.5, 22.0)):
        opt.tell([x], "real", y)
    for x in (0.48, 0.5, 0.52, 0.5, 0.55):
        opt.tell([x], "sim", f_sim(x), fell=True)
    free = opt.recommend()[0]
    assert opt.fall_probability([free])[0] > 0.1
    gated = opt.recommend(max_fall_probability=0.1)[0]
    assert opt.fall_probability([gated])[0] <= 0.1 + 1e-9 and abs(gated[0] - free[0]) > 0.05
    assert opt.recommend(max_fall_probability=1.0)[0] == pytest.approx(free)
    # a gate nothing passes: the minimizer over the whole box, as documented
    assert opt.recommend(max_fall_probability=0.0)[0] == pytest.approx(free)
