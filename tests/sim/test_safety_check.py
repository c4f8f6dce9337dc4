"""The pre-trial safety check in real PyBullet: with the robot's command latency (3 cycles) the simulator
falls at gains where the emulated robot falls (ankle2d (0.75, 0.05): 9 of its 30 walks) and the nominal
simulator does not; at the expert's gains neither falls. Walks are seeded: a check is reproducible."""
import pytest

from simreal.workers.sim.safety_check import SimSafetyCheck

FALL_PRONE = {"ankle_tilt.p": 0.75, "ankle_tilt.d": 0.05}
EXPERT = {"ankle_tilt.p": 0.1, "ankle_tilt.d": 0.05}


def test_the_latency_check_refuses_fall_prone_gains_the_nominal_simulator_passes():
    latency = SimSafetyCheck(repeats=8, max_falls=0, sim={"command_latency_cycles": 3})
    refused = latency.run("ankle2d", FALL_PRONE, seed=1234)
    assert not refused.passed and refused.falls >= 2, refused
    assert refused.describe().startswith(f"refused: {refused.falls} of 8 walks fell")
    again = latency.run("ankle2d", FALL_PRONE, seed=1234)
    assert (again.falls, again.costs) == (refused.falls, refused.costs)  # seeded: the same walks
    nominal = SimSafetyCheck(repeats=8, max_falls=0).run("ankle2d", FALL_PRONE, seed=1234)
    assert nominal.passed and nominal.falls == 0, nominal
    expert = latency.run("ankle2d", EXPERT, seed=1234)
    assert expert.passed and expert.falls == 0 and len(expert.costs) == 8


def test_check_settings_are_validated():
    with pytest.raises(ValueError, match="max_falls"):
        SimSafetyCheck(repeats=4, max_falls=4)
    with pytest.raises(TypeError):
        SimSafetyCheck(sim={"no_such_field": 1})
