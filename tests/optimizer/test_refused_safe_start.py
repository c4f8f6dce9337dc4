"""A safe start S₀ that was refused or given up (`tell_refused`) is out of the real asks like any other refused
point: while the safe set is S₀ alone the robot then waits (NoFeasiblePoint) instead of being sent the gains
the operator abandoned, or the check refused, again; `forget_refusal` brings S₀ back."""
import numpy as np
import pytest

from simreal.optimizer import MultiFidelityEntropySearch, NoFeasiblePoint

MODEL = dict(lengthscale_fraction=0.25, sigma_sim=20.0, sigma_error=15.0, mean_sim=40.0, mean_error=0.0,
             noise_sim=0.5, noise_error=1.0, n_starts=64, n_representers=30, n_innovations=50)
START = 0.35


def _opt(safe_step: float | None) -> MultiFidelityEntropySearch:
    opt = MultiFidelityEntropySearch([(0.0, 1.0)], {"sim": 1.0, "real": 5.0}, 0, safe_cost_limit=45.0,
                                     safe_confidence=2.0, safe_starts=[[START]], safe_step=safe_step, **MODEL)
    for x in np.linspace(0.0, 1.0, 12):
        opt.tell([x], "sim", 20.0 + 60.0 * (x - 0.8) ** 2)
    return opt


@pytest.mark.parametrize("safe_step", [0.15, None])
@pytest.mark.parametrize("fall_evidence", [False, True])
def test_a_refused_safe_start_is_not_asked_again_until_the_refusal_is_forgotten(safe_step, fall_evidence):
    opt = _opt(safe_step)
    s = opt.ask(fidelity="real", max_fall_probability=0.2)
    assert s.x[0] == pytest.approx(START)  # before any real walk S = S₀
    opt.withdraw(s)
    opt.tell_refused(s.x, fall_evidence=fall_evidence)
    try:
        again = opt.ask(fidelity="real", max_fall_probability=0.2)
    except NoFeasiblePoint:
        pass  # nothing else is safe yet: the robot waits
    else:
        assert abs(again.x[0] - START) > opt.safety.refused_radius, again.x
    assert opt.ask().fidelity == "sim"  # the simulations go on
    opt.forget_refusal([START])
    assert opt.ask(fidelity="real", max_fall_probability=0.2).x[0] == pytest.approx(START)
