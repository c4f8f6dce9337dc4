"""The test functions' optima match the published values (REFERENCE.md §2)."""
import numpy as np
import pytest
from scipy.optimize import minimize_scalar, minimize

from simreal.workers.function.functions import FUNCTIONS


def test_forrester_optima():
    f = FUNCTIONS["forrester"]
    hi = minimize_scalar(lambda x: float(f.high(np.array([x]))), bounds=(0.6, 0.9), method="bounded")
    assert hi.x == pytest.approx(0.757249, abs=1e-4)
    assert hi.fun == pytest.approx(-6.020740, abs=1e-5)
    lo = minimize_scalar(lambda x: float(f.low(np.array([x]))), bounds=(0.0, 0.3), method="bounded")
    assert lo.x == pytest.approx(0.092393, abs=1e-4)
    assert lo.fun == pytest.approx(0.665095, abs=1e-5)


def test_branin_optima_on_the_upper_edge():
    f = FUNCTIONS["branin"]
    grid = np.stack(np.meshgrid(np.linspace(-5, 10, 1501), np.linspace(0, 15, 1501)), axis=-1)
    hi = f.high(grid)
    i = np.unravel_index(np.argmin(hi), hi.shape)
    assert hi[i] == pytest.approx(-333.9160, abs=0.05)
    assert grid[i][1] == pytest.approx(15.0)
    res = minimize(lambda x: float(f.high(x)), grid[i], bounds=f.bounds)
    assert res.x[0] == pytest.approx(-3.78609, abs=1e-3)
    assert res.fun == pytest.approx(-333.9160, abs=1e-3)
    lo = f.low(grid)
    assert lo.min() == pytest.approx(-258.6119, abs=0.05)


def test_unknown_fidelity_is_refused():
    with pytest.raises(ValueError, match="unknown fidelity"):
        FUNCTIONS["forrester"](np.array([0.5]), "medium")
