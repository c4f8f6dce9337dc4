"""Direct evaluation of the emulated robot (no pty, faster than real time) and `simreal trial --fidelity
real` against the fake robot."""
from __future__ import annotations

import json
import subprocess
import sys

import pytest

from simreal.workers.gait.scenarios import get_scenario
from simreal.workers.robot.direct import evaluate_direct
from simreal.workers.robot.gap import RealityGap
from simreal.workers.robot.real_trial import ParamsRefused, run_real_trial

SHORT = get_scenario("ankle2d").with_sequence(on_spot_s=1.0, forward_s=1.0)
EXPERT = {"ankle_tilt.p": 0.3, "ankle_tilt.d": 0.0}
FIELDS = {"cost", "costs", "fell", "stability", "penalty", "distance_m", "sim_seconds", "wall_seconds"}


def test_direct_evaluation_is_reproducible_and_seeded():
    a = evaluate_direct(SHORT, EXPERT, seed=3)
    b = evaluate_direct(SHORT, EXPERT, seed=3)
    c = evaluate_direct(SHORT, EXPERT, seed=4)
    assert FIELDS <= set(a)
    assert a["cost"] == b["cost"] and a["costs"] == [a["cost"]]
    assert c["cost"] != a["cost"]
    assert a["sim_seconds"] == pytest.approx(2.0) and not a["fell"]
    assert a["distance_m"] > 0.0  # it walked forward


def test_the_gap_changes_the_cost():
    """The same walk with the default gap and with a gap of (almost) nothing but noise differ."""
    none = RealityGap(trunk_mass_scale=1.0, trunk_com_offset=(0.0, 0.0, 0.0), foot_friction=1.0,
                      servo_gain_scale=1.0, backlash_rad=0.0, command_latency_cycles=0)
    with_gap = evaluate_direct(SHORT, EXPERT, seed=0)
    without = evaluate_direct(SHORT, EXPERT, seed=0, gap=none)
    assert abs(with_gap["cost"] - without["cost"]) > 0.05 * without["cost"]


def test_real_trial_refuses_out_of_bounds_before_opening_the_port(tmp_path):
    with pytest.raises(ParamsRefused, match="outside its bounds"):
        run_real_trial("ankle2d", {"ankle_tilt.p": 2.0, "ankle_tilt.d": 0.0}, str(tmp_path / "no-such-port"),
                       confirm=False)


@pytest.mark.slow
def test_simreal_trial_fidelity_real_against_the_fake_robot(fake_robot_factory):
    fake = fake_robot_factory()
    out = subprocess.run([sys.executable, "-m", "simreal.cli", "trial", "--fidelity", "real", "--port",
                          str(fake.link), "--scenario", "ankle2d", "--params", "ankle_tilt.p=0.3,ankle_tilt.d=0",
                          "--sequence", "on_spot_s=1,forward_s=2", "--no-confirm", "--json"],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr
    result = json.loads(out.stdout.strip().splitlines()[-1])
    assert FIELDS <= set(result)
    assert result["sim_seconds"] == pytest.approx(3.0, abs=0.02) or result["fell"]
    assert result["timing"]["cycles"] >= 300 and result["timing"]["late_cycles"] < result["timing"]["cycles"]
    assert result["wall_seconds"] >= result["sim_seconds"]  # real time
    assert result["distance_m"] is None  # the robot does not know where it is


def test_trace_has_the_estimate_and_the_truth_and_they_agree():
    """Through IMU registers and the attitude filter, the controller's fused pitch/roll track the
    emulated body's true ones (the gap's IMU noise and the walking accelerations make them differ)."""
    import numpy as np

    out = evaluate_direct(SHORT, {"ankle_tilt.p": 0.1, "ankle_tilt.d": 0.0}, seed=0, trace=True)
    tr = {k: np.asarray(v) for k, v in out["trace"].items()}
    assert len(tr["true_pitch"]) == len(tr["pitch"]) == len(tr["t"])
    for plane in ("pitch", "roll"):
        err = tr[plane] - tr[f"true_{plane}"]
        assert np.abs(err).max() < 0.06, plane
        assert np.std(tr[plane]) > 2 * np.std(err)  # the estimate carries the motion, not just noise


def test_a_robot_that_does_not_stand_upright_is_not_walked():
    """Standing on a 0.2 rad slope the robot leans beyond the 0.1 rad readiness limit: the trial ends
    before the gait starts, with a reason, in the safe state."""
    from simreal.workers.robot.serial_plant import NotUpright

    slope = RealityGap(ground_tilt=(0.0, 0.2))
    with pytest.raises(NotUpright, match="does not stand upright .* reset it"):
        evaluate_direct(SHORT, EXPERT, seed=0, gap=slope)
    with pytest.raises(NotUpright):  # standing it up again does not help on a slope
        evaluate_direct(SHORT, EXPERT, seed=0, gap=slope, restand=2)


def test_a_stand_up_that_ends_on_the_toes_is_retried_with_a_fresh_draw():
    """Seed 40900 (found by scanning 150 stand-ups, ≈ 3 % of which end leaning ≈ 0.17 rad forward on the
    toes with the default gap) is refused as it stands; with restand the next draw stands and walks."""
    from simreal.workers.robot.serial_plant import NotUpright

    with pytest.raises(NotUpright, match="fused pitch \\+0\\.1"):
        evaluate_direct(SHORT, EXPERT, seed=40900)
    out = evaluate_direct(SHORT, EXPERT, seed=40900, restand=3)
    assert out["restands"] == 1 and not out["fell"]
    assert evaluate_direct(SHORT, EXPERT, seed=3, restand=3)["restands"] == 0
