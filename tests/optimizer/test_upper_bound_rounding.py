"""x = lo + u (hi − lo) at u = 1 must be hi itself, not hi plus an ulp: the broker refuses a trial whose params
lie outside the study's bounds (lo ≤ x ≤ hi exactly), and the robot must never be asked outside them."""
from simreal.optimizer.api import MultiFidelityEntropySearch

LO, HI = -4.8, 3.1  # lo + (hi − lo) = 3.1000000000000005 in floating point


def _opt(dim: int) -> MultiFidelityEntropySearch:
    return MultiFidelityEntropySearch([(LO, HI)] + [(0.0, 1.0)] * (dim - 1), seed=0, mean_sim=0.0, mean_error=0.0,
                                      sigma_sim=1.0, sigma_error=0.5, n_starts=64, min_iterations=0)


def test_points_at_the_upper_bound_come_back_inside_it():
    opt = _opt(2)
    opt.add_pending([HI, 1.0], "sim")
    opt.tell([HI, 0.5], "real", -3.0)
    (x_pending, _), = opt.pending
    assert x_pending[0] <= HI and x_pending[1] <= 1.0
    assert opt.told[-1].x[0] <= HI


def test_asks_and_the_recommendation_stay_inside_bounds_whose_low_end_is_not_zero():
    opt = _opt(1)
    for _ in range(12):  # a cost that falls towards hi: some asks land on the upper bound (u = 1)
        s = opt.ask()
        for x in (s.x, *s.candidates.values()):
            assert LO <= x[0] <= HI, repr(x[0])
        opt.tell(s.x, s.fidelity, -3.0 * (s.x[0] - LO) / (HI - LO))
    x, _, _ = opt.recommend()
    assert LO <= x[0] <= HI, repr(x[0])
