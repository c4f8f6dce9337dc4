"""The robot worker end to end: a real broker, the fake robot on a real pty (PyBullet with the reality
gap) and `simreal worker robot`, all separate processes on loopback. Real-time trials, kept short."""
from __future__ import annotations

import os
import signal
import time

import pytest

from simreal.broker.processes import wait_workers
from simreal.workers.gait.joints import JOINT_INDEX, SERVO_IDS
from simreal.workers.robot import registers as reg
from simreal.workers.robot.driver import Cm730Driver
from simreal.workers.robot.serial_plant import crouch_pose

SHORT = {"on_spot_s": 1.0, "forward_s": 1.0}
BOUNDS = {"ankle_tilt.p": [0.0, 40.0], "ankle_tilt.d": [0.0, 0.2]}


def _study(c, name: str, sequence: dict) -> None:
    c.create_study(name, {"bounds": BOUNDS, "task": {"scenario": "ankle2d", "sequence": sequence}})


def _wait_running(c, tid: str, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while c.get(tid).state != "running":
        assert time.monotonic() < deadline, "the trial never started"
        time.sleep(0.05)


@pytest.mark.slow
def test_real_trials_complete_and_a_huge_gain_falls_into_the_safe_state(robot_cluster):
    from simreal.workers.gait.scenarios import get_scenario
    from simreal.workers.sim.trial import run_sim_trial

    rc = robot_cluster
    rc.start_broker()
    rc.start_fake()
    rc.start_worker("--limit", "ankle_tilt.p=0:40")  # the operator allows the gain that falls below
    with rc.client() as c:
        wait_workers(c, 1, fidelity="real")
        _study(c, "walk", SHORT)
        expert = {"ankle_tilt.p": 0.1, "ankle_tilt.d": 0.0}  # stands in the sim and on the robot
        record = c.wait(c.submit("walk", "real", expert), timeout=60)
        assert record.state == "done", rc.logs_text()
        assert not record.fell
        # plausible next to the sim cost of the same gains on the same short walk (the gap moves it)
        sim = run_sim_trial(get_scenario("ankle2d").with_sequence(**SHORT), expert, repeats=1, seed=0)
        assert not sim["fell"]
        assert 0.3 * sim["cost"] < record.cost < 3.0 * sim["cost"], (record.cost, sim["cost"])
        assert record.components["sim_seconds"] == pytest.approx(2.0, abs=0.02)
        # its timing is kept with it: every 10 ms cycle of the ramp, the settling and the 2 s walk
        timing = {k: record.components[k] for k in ("cycles", "late_cycles", "missing_imu", "link_retries",
                                                    "link_timeouts", "link_stale_replies")}
        assert 200 <= timing["cycles"] <= 400, timing
        assert 0 <= timing["late_cycles"] < timing["cycles"] and timing["missing_imu"] < 10, timing

        huge = {"ankle_tilt.p": 30.0, "ankle_tilt.d": 0.0}
        record = c.wait(c.submit("walk", "real", huge), timeout=60)
        assert record.state == "done", rc.logs_text()
        assert record.fell
        assert record.components["safe_state_reached"] == 1.0
        assert record.components["sim_seconds"] < 2.0
    # the servos were left crouching: read the knee and hip goals back through the port
    driver = Cm730Driver.open(str(rc.link), timeout=0.05, retries=5)
    try:
        want = reg.DEFAULT_CALIBRATION.to_ticks(crouch_pose())
        for joint in ("left_knee", "right_knee", "left_hip_pitch", "right_ankle_pitch"):
            i = JOINT_INDEX[joint]
            goal = driver.read(SERVO_IDS[i], reg.MX_GOAL_POSITION, 2)
            assert goal[0] | (goal[1] << 8) == want[i], joint
            assert driver.read(SERVO_IDS[i], reg.MX_TORQUE_ENABLE, 1) == b"\x01"  # crouch holds torque
    finally:
        driver.close()


@pytest.mark.slow
def test_fake_robot_killed_mid_trial_fails_it_and_the_worker_serves_the_next(robot_cluster):
    rc = robot_cluster
    rc.start_broker()
    fake = rc.start_fake()
    worker = rc.start_worker()
    with rc.client() as c:
        wait_workers(c, 1, fidelity="real")
        _study(c, "long", {"on_spot_s": 3.0, "forward_s": 3.0})
        _study(c, "short", SHORT)
        tid = c.submit("long", "real", {"ankle_tilt.p": 0.3, "ankle_tilt.d": 0.0})
        _wait_running(c, tid)
        time.sleep(2.0)  # walking by now (≈ 1.2 s of power-up, ramp and settling first)
        fake.kill()
        record = c.wait(tid, timeout=30)
        assert record.state == "failed", rc.logs_text()
        assert any("serial link lost" in r for r in record.reasons), record.reasons
        assert worker.poll() is None  # the worker survived
        time.sleep(0.5)
        rc.start_fake("--seed", "1")  # the port comes back
        record = c.wait(c.submit("short", "real", {"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.0}), timeout=60)
        assert record.state == "done", rc.logs_text()
        assert worker.poll() is None


@pytest.mark.slow
def test_sigint_during_a_trial_stops_safely_and_reports_interrupted(robot_cluster):
    rc = robot_cluster
    rc.start_broker()
    rc.start_fake()
    worker = rc.start_worker("--safe-state", "torque-off")
    with rc.client() as c:
        wait_workers(c, 1, fidelity="real")
        _study(c, "long", {"on_spot_s": 3.0, "forward_s": 3.0})
        tid = c.submit("long", "real", {"ankle_tilt.p": 0.3, "ankle_tilt.d": 0.0})
        _wait_running(c, tid)
        time.sleep(2.0)
        os.kill(worker.pid, signal.SIGINT)
        record = c.wait(tid, timeout=30)
        assert record.state == "interrupted", rc.logs_text()
        assert any("SIGINT" in r for r in record.reasons), record.reasons
        assert record.cost is None
        assert worker.wait(15) == 0  # the worker stops after reporting
    driver = Cm730Driver.open(str(rc.link), timeout=0.05, retries=5)
    try:  # torque-off safe state: every servo limp
        for sid in (SERVO_IDS[0], SERVO_IDS[12], SERVO_IDS[-1]):
            assert driver.read(sid, reg.MX_TORQUE_ENABLE, 1) == b"\x00"
    except Exception as exc:
        raise AssertionError(f"{exc}\n{rc.logs_text()}") from exc
    finally:
        driver.close()
