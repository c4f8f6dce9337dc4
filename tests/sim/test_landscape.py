"""The ankle2d study is meaningful: an interior optimum well below the zero-gain cost, large gains fall.

A coarse 3×3 grid of full walks (3 s on the spot, then forward), 2 repeats per point. Measured with
3 repeats (python -m simreal.workers.sim.landscape --grid ankle_tilt.p=0,0.5,1.5
--grid ankle_tilt.d=0,0.1,0.3): zero 31.0, best (0.5, 0.1) 19.4 (37% lower), P 1.5 without D falls 3/3 (at 0.3 m/s).
"""
from __future__ import annotations

import pytest

from simreal.workers.gait.scenarios import get_scenario
from simreal.workers.sim.landscape import measure_grid
from simreal.workers.sim.trial import SimTrialRunner

pytestmark = pytest.mark.slow

SCENARIO = get_scenario("ankle2d")
P_MAX, D_MAX = SCENARIO.x_max
GRID = {"ankle_tilt.p": [0.0, P_MAX / 3, P_MAX], "ankle_tilt.d": [0.0, D_MAX / 3, D_MAX]}


@pytest.fixture(scope="module")
def grid():
    with SimTrialRunner(jobs=2) as runner:
        rows = measure_grid(SCENARIO, GRID, repeats=2, seed=1, runner=runner)
    return {(r["params"]["ankle_tilt.p"], r["params"]["ankle_tilt.d"]): r for r in rows}


def test_zero_gains_walk_but_wobble(grid):
    zero = grid[(0.0, 0.0)]
    assert zero["falls"] == 0
    # The walk's forward lean is a systematic error the feedback can correct: S well above 0.
    assert zero["stability"] > 15.0


def test_best_point_is_interior_and_at_least_20_percent_below_zero_gains(grid):
    zero = grid[(0.0, 0.0)]
    best_key, best = min(grid.items(), key=lambda kv: kv[1]["cost"])
    assert best["falls"] == 0
    assert best["cost"] <= 0.8 * zero["cost"], (best_key, best["cost"], zero["cost"])
    p, d = best_key
    assert 0.0 < p < P_MAX and 0.0 < d < D_MAX, best_key  # needs both gains, neither at its bound


def test_the_largest_gains_fall(grid):
    largest_p = grid[(P_MAX, 0.0)]
    assert largest_p["falls"] == largest_p["repeats"]
    assert largest_p["cost"] > max(r["cost"] for r in grid.values() if r["falls"] == 0)
    # A fall costs at least F₀, and at most its documented bound plus ν.
    assert all(SCENARIO.fall_cost.offset <= c <= SCENARIO.fall_cost.bound(SCENARIO.sequence.duration) + 7.5
               for c in largest_p["costs"])
