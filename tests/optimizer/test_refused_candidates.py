"""A real candidate refused by the pre-trial safety check (`tell_refused`): the fall model learns a fall of a
simulation there (less than a fall of the robot), the safe set keeps a ball of r/2 around it out, the cost GP
learns nothing, and the next ask is somewhere else."""
import numpy as np
import pytest

from simreal.optimizer import MultiFidelityEntropySearch, NoFeasiblePoint

MODEL = dict(lengthscale_fraction=0.25, sigma_sim=20.0, sigma_error=15.0, mean_sim=40.0, mean_error=0.0,
             noise_sim=0.5, noise_error=1.0, n_starts=64, n_representers=30, n_innovations=50)


def _opt(safe_step=0.15, **kw):
    opt = MultiFidelityEntropySearch([(0.0, 1.0)], {"sim": 1.0, "real": 5.0}, 0, safe_cost_limit=45.0,
                                     safe_confidence=2.0, safe_starts=[[0.35]], safe_step=safe_step, **MODEL, **kw)
    for x in np.linspace(0.0, 1.0, 12):
        opt.tell([x], "sim", 20.0 + 60.0 * (x - 0.8) ** 2)
    opt.tell([0.35], "real", 30.0)
    opt.tell([0.45], "real", 26.0)
    return opt


def test_a_refused_candidate_is_not_asked_again_and_raises_the_fall_probability_there():
    opt = _opt()
    s = opt.ask(fidelity="real", max_fall_probability=0.2)
    x = float(s.x[0])
    assert x > 0.45  # the walks lead towards the simulator's optimum
    before = opt.fall_probability([[x]])[0]
    n_gp, pending = len(opt.gp.x), len(opt.pending)
    opt.withdraw(s)
    opt.tell_refused(s.x)
    assert len(opt.gp.x) == n_gp == 14 and len(opt.told) == 14  # no walk: the cost model learns nothing
    assert len(opt.pending) == pending - 1
    after = opt.fall_probability([[x]])[0]
    assert after > before + 0.03
    robot_fell = _opt()  # the same told trials and a fall of the robot itself at x
    robot_fell.tell(s.x, "real", 100.0, fell=True)
    assert after < robot_fell.fall_probability([[x]])[0]
    assert opt.refused and opt.refused[0][0] == pytest.approx(x)
    # the safe set keeps the ball of r/2 = 0.075 around it out; beyond it the set is as before
    post = opt.gp.posterior()
    inside = opt.safety.contains(post, np.array([[x], [x + 0.07], [x - 0.07]]), opt._stood(), opt._refused_unit())
    assert not inside.any()
    beyond = np.array([[x - 0.08]])  # just outside the ball, within a step of the walk at 0.45
    assert opt.safety.contains(post, beyond, opt._stood(), None)[0]
    assert opt.safety.contains(post, beyond, opt._stood(), opt._refused_unit())[0]
    nxt = opt.ask(fidelity="real", max_fall_probability=0.2)
    assert abs(float(nxt.x[0]) - x) > 0.075


def test_without_fall_evidence_a_refusal_only_keeps_its_ball_out():
    opt, plain = _opt(refused_fall_evidence=False), _opt()
    s = opt.ask(fidelity="real", max_fall_probability=0.2)
    x = float(s.x[0])
    before = opt.fall_probability([[0.0], [x], [1.0]])
    opt.withdraw(s)
    opt.tell_refused(s.x)
    assert opt.fall_probability([[0.0], [x], [1.0]]) == pytest.approx(before)
    assert not opt.safety.contains(opt.gp.posterior(), np.array([[x + 0.07]]), opt._stood(), opt._refused_unit())[0]
    assert abs(float(opt.ask(fidelity="real", max_fall_probability=0.2).x[0]) - x) > 0.075
    plain_s = plain.ask(fidelity="real", max_fall_probability=0.2)
    plain.withdraw(plain_s)
    plain.tell_refused(plain_s.x)
    assert plain.fall_probability([[x]])[0] > before[1]  # the default also tells the fall model


def test_without_a_step_a_refused_candidate_still_leaves_its_ball_out_and_is_not_asked_again():
    from simreal.optimizer.safety import REFUSED_RADIUS

    opt = _opt(safe_step=None, refused_fall_evidence=False)  # only the ball can keep it out
    s = opt.ask(fidelity="real", max_fall_probability=0.2)
    x = float(s.x[0])
    post = opt.gp.posterior()
    probe = np.array([[x], [x + 0.9 * REFUSED_RADIUS], [x - 0.9 * REFUSED_RADIUS]])
    assert opt.safety.contains(post, probe, opt._stood(), opt._refused_unit()).all()  # in S before
    opt.withdraw(s)
    opt.tell_refused(s.x)
    assert not opt.safety.contains(post, probe, opt._stood(), opt._refused_unit()).any()
    assert abs(float(opt.ask(fidelity="real", max_fall_probability=0.2).x[0]) - x) > REFUSED_RADIUS


def test_refusing_every_candidate_leaves_no_safe_real_point():
    opt = _opt()
    for _ in range(20):
        try:
            s = opt.ask(fidelity="real", max_fall_probability=0.2)
        except NoFeasiblePoint:
            break
        opt.withdraw(s)
        opt.tell_refused(s.x)
    else:
        pytest.fail("20 refusals and the set still offers real candidates")
    assert 2 <= len(opt.refused) < 20
    assert opt.ask().fidelity == "sim"  # the simulations go on


def test_a_refusal_is_checked_like_a_told_point():
    opt = _opt()
    with pytest.raises(ValueError, match="outside the bounds"):
        opt.tell_refused([1.5])
    with pytest.raises(ValueError, match="finite"):
        opt.tell_refused([float("nan")])
    assert not opt.refused
