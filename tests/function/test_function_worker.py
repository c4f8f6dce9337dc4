"""The function worker's evaluate: fidelity sim is the low function, real the high one."""
from __future__ import annotations

import numpy as np
import pytest

from simreal.broker.worker_loop import TrialContext, TrialFailed, _outcome
from simreal.workers.function.functions import FUNCTIONS
from simreal.workers.function.worker import make_evaluate


def ctx(fidelity: str, params: dict, task: dict | None = None, repeats: int = 1) -> TrialContext:
    return TrialContext("t", "s", fidelity, 1, params, {}, repeats, 0, task or {})


@pytest.mark.parametrize("name, params", [("forrester", {"x1": 0.757249}), ("branin", {"x1": -3.78609, "x2": 15.0})])
def test_each_fidelity_evaluates_its_function(name, params):
    f = FUNCTIONS[name]
    x = np.array(list(params.values()))
    evaluate = make_evaluate(name)
    real = evaluate(ctx("real", params, repeats=3))
    assert real["cost"] == pytest.approx(f.f_opt_high, abs=1e-4)
    assert real["costs"] == [real["cost"]] * 3
    assert evaluate(ctx("sim", params))["cost"] == pytest.approx(float(f.low(x)))
    assert real["fell"] is False


def test_the_study_task_chooses_the_function():
    out = make_evaluate("forrester")(ctx("real", {"x1": 0.0, "x2": 0.0}, {"function": "branin"}))
    assert out["cost"] == pytest.approx(float(FUNCTIONS["branin"].high(np.array([0.0, 0.0]))))


def test_bad_tasks_and_params_fail_the_trial_with_a_reason():
    with pytest.raises(TrialFailed, match="unknown function 'nope'"):
        make_evaluate("forrester")(ctx("sim", {"x1": 0.1}, {"function": "nope"}))
    with pytest.raises(TrialFailed, match="missing x2"):
        make_evaluate("branin")(ctx("sim", {"x1": 0.1}))
    with pytest.raises(ValueError, match="unknown function"):
        make_evaluate("nope")


def test_outcomes_of_evaluate_become_results_or_failures():
    good = _outcome(ctx("sim", {"x1": 0.5}), make_evaluate("forrester"), "w")
    assert good[0] == "result" and good[1]["attempt"] == 1 and good[1]["worker"] == "w"
    nan = _outcome(ctx("sim", {}), lambda c: {"cost": float("nan")}, "w")
    assert nan[0] == "failure" and "not finite" in nan[1]["reason"]
    boom = _outcome(ctx("sim", {}), lambda c: 1 / 0, "w")
    assert boom == ("failure", {"worker": "w", "trial_id": "t", "attempt": 1, "reason": "division by zero",
                                "interrupted": False})
    extra = _outcome(ctx("sim", {}), lambda c: {"cost": 1.0, "colour": 2}, "w")
    assert extra[0] == "failure" and "colour" in extra[1]["reason"]
