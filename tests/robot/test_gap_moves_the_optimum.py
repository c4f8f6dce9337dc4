"""The default reality gap is systematic: it moves the optimum, so that simulation alone is visibly not
enough (issue: "the gap matters"). Full 10 s walks at two points of ankle2d, three seeds each (common
random numbers: the same seeds at both points)."""
from __future__ import annotations

import numpy as np

from simreal.workers.gait.scenarios import get_scenario
from simreal.workers.robot.direct import evaluate_direct
from simreal.workers.sim.trial import run_sim_trial

ANKLE2D = get_scenario("ankle2d")
REAL_OPTIMUM = {"ankle_tilt.p": 0.5, "ankle_tilt.d": 0.1}  # the real dense grid's argmin
SIM_PLATEAU = {"ankle_tilt.p": 0.75, "ankle_tilt.d": 0.2}  # the sim dense grid's argmin
SEEDS = (0, 1, 2)


def _real(params) -> float:
    return float(np.mean([evaluate_direct(ANKLE2D, params, seed=s)["cost"] for s in SEEDS]))


def test_the_sim_optimum_costs_at_least_ten_percent_more_on_the_emulated_robot():
    sim_at_plateau = run_sim_trial(ANKLE2D, SIM_PLATEAU, repeats=3, seed=0, jobs=1)["cost"]
    sim_at_optimum = run_sim_trial(ANKLE2D, REAL_OPTIMUM, repeats=3, seed=0, jobs=1)["cost"]
    assert sim_at_plateau < sim_at_optimum  # the simulation prefers the plateau ...
    real_at_plateau, real_at_optimum = _real(SIM_PLATEAU), _real(REAL_OPTIMUM)
    assert real_at_plateau > 1.10 * real_at_optimum  # ... which the emulated robot punishes
