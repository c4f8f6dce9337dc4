"""run_walk and the GaitController on the PyBullet plant: the trace, the cost, fall handling."""
from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest

from simreal.workers.gait.controller import TRACE_FIELDS
from simreal.workers.gait.cost import FallThresholds
from simreal.workers.gait.scenarios import get_scenario
from simreal.workers.gait.walk import run_walk
from simreal.workers.sim.pybullet_plant import PyBulletPlant

SHORT = get_scenario("ankle2d").with_sequence(on_spot_s=0.5, forward_s=1.0)


def test_walk_trace_and_stability_integral():
    params = {"ankle_tilt.p": 0.5, "ankle_tilt.d": 0.1}
    with PyBulletPlant(seed=3) as plant:
        r = run_walk(plant, SHORT, params, seed=3)
    assert not r.fell and r.sim_seconds == pytest.approx(1.5)
    tr = r.trace
    assert set(tr) == set(TRACE_FIELDS)
    n = len(tr["t"])
    assert n == 151 and all(len(v) == n for v in tr.values())  # cycles 0..150 at 100 Hz
    assert np.all(np.diff(tr["t"]) > 0) and np.all(np.abs(tr["phase"]) <= math.pi)
    # S in rad·cycles is the sum of |e_P,pitch| over the cycles; the cost adds ν.
    assert r.stability == pytest.approx(np.abs(tr["e_p_pitch"]).sum(), rel=1e-9)
    assert r.cost == pytest.approx(r.stability + SHORT.penalty_of(params))
    assert tr["v_x"][-1] > 0.1  # walking forward by the end
    assert r.distance_m is not None and r.distance_m > 0.0


class _NoSeedPlant(PyBulletPlant):
    """A plant whose reset takes no seed, like the serial plant."""

    def reset(self):  # type: ignore[override]
        return super().reset()


def test_a_fall_ends_the_walk_with_the_bounded_fall_cost_and_a_safe_stop():
    hair_trigger = dataclasses.replace(SHORT, fall=FallThresholds(pitch=0.001, roll=0.5))
    with _NoSeedPlant(seed=1) as plant:
        r = run_walk(plant, hair_trigger, hair_trigger.zero(), seed=99)
        assert plant._stopped  # safe_stop ran
    assert r.fell and "pitch" in r.fall_reason
    assert r.sim_seconds < 0.2
    duration = hair_trigger.sequence.duration
    assert r.stability == pytest.approx(hair_trigger.fall_cost(r.raw_stability, r.sim_seconds, duration))
    assert hair_trigger.fall_cost.offset <= r.stability <= hair_trigger.fall_cost.bound(duration)
