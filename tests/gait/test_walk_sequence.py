"""A walking sequence must walk: one that lasts no time is refused, by the sim worker too, because its
walk costs ≈ ν(x), far below any walk, and recorded it would pass for the optimum."""
from __future__ import annotations

import pytest

from simreal.broker.worker_loop import TrialFailed
from simreal.workers.gait.scenarios import get_scenario
from simreal.workers.gait.sequence import WalkSequence
from simreal.workers.sim.trial import run_sim_trial
from simreal.workers.sim.worker import scenario_for_task


def test_a_sequence_of_no_time_is_refused_and_the_shortest_walk_is_one_cycle():
    with pytest.raises(ValueError, match="on_spot_s \\+ forward_s must be > 0"):
        WalkSequence(on_spot_s=0.0, forward_s=0.0)
    with pytest.raises(TrialFailed, match="task 'sequence'.*must be > 0"):  # the trial fails with its reason
        scenario_for_task({"scenario": "ankle2d", "sequence": {"on_spot_s": 0, "forward_s": 0}})
    # each phase alone may be empty, and the shortest sequence still walks a cycle
    assert WalkSequence(on_spot_s=0.0, forward_s=2.0).duration == 2.0
    assert WalkSequence(on_spot_s=2.0, forward_s=0.0).duration == 2.0
    short = get_scenario("ankle2d").with_sequence(on_spot_s=0.001, forward_s=0.0)
    out = run_sim_trial(short, {"ankle_tilt.p": 0.1, "ankle_tilt.d": 0.05}, repeats=1, seed=0)
    assert out["sim_seconds"] >= 0.01 and out["cost"] > out["penalty"]
