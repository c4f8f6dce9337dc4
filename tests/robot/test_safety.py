"""The robot worker's safety rules that need no broker: out-of-bounds refusal with nothing sent, the IMU
watchdog (fake robot frozen), repeated checksum errors, the operator prompts."""
from __future__ import annotations

import os
import re
import signal
import threading
import time

import numpy as np
import pytest

from simreal.broker.worker_loop import TrialContext, TrialFailed
from simreal.protocol.records import REFUSED_PREFIX
from simreal.workers.gait.joints import N_JOINTS
from simreal.workers.gait.plant import JointCommand
from simreal.workers.robot.direct import EmulatedClock, LoopbackTransport
from simreal.workers.robot.driver import Cm730Driver
from simreal.workers.robot.emulated import build_robot
from simreal.workers.robot.limits import WalkLimits
from simreal.workers.robot.serial_plant import PlantFault, SerialPlant
from simreal.workers.robot.worker import RobotWorker

BOUNDS = {"ankle_tilt.p": (0.0, 1.0), "ankle_tilt.d": (0.0, 0.2)}


def _ctx(params: dict) -> TrialContext:
    return TrialContext("t1", "s", "real", 1, params, BOUNDS, 1, 0, {"scenario": "ankle2d"})


@pytest.mark.parametrize("params, match", [
    ({"ankle_tilt.p": 1.5, "ankle_tilt.d": 0.0}, "outside its bounds"),
    ({"ankle_tilt.p": -0.1, "ankle_tilt.d": 0.0}, "outside its bounds"),
    ({"ankle_tilt.p": float("nan"), "ankle_tilt.d": 0.0}, "not finite|outside"),
    ({"ankle_tilt.p": 0.5}, "needs a value|missing"),
])
def test_out_of_bounds_is_refused_and_nothing_reaches_the_servos(fake_robot_factory, params, match):
    fake = fake_robot_factory("--backend", "simple")
    worker = RobotWorker(str(fake.link), confirm=False)
    with pytest.raises(TrialFailed, match=match):
        worker.evaluate(_ctx(params))
    out = fake.stop()
    assert re.search(r"\b0 requests\b", out), out  # not one packet arrived at the bus
    assert worker.needs_reset is None


@pytest.mark.parametrize("limits, params, match", [
    ({}, {"ankle_tilt.p": 1.8, "ankle_tilt.d": 0.0}, r"this robot's limit \[0.0, 1.5\]"),  # the scenario's box
    ({"ankle_tilt.d": (0.0, 0.1)}, {"ankle_tilt.p": 0.5, "ankle_tilt.d": 0.15}, r"limit \[0.0, 0.1\]"),
])
def test_gains_inside_the_studys_bounds_but_outside_the_robots_limits_are_refused(fake_robot_factory, limits,
                                                                                  params, match):
    fake = fake_robot_factory("--backend", "simple")
    worker = RobotWorker(str(fake.link), confirm=False, limits=limits)
    ctx = _ctx(params)
    ctx.bounds = {"ankle_tilt.p": (0.0, 40.0), "ankle_tilt.d": (0.0, 0.3)}  # a study that searches wider
    with pytest.raises(TrialFailed, match=match):
        worker.evaluate(ctx)
    out = fake.stop()
    assert re.search(r"\b0 requests\b", out), out  # not one packet arrived at the bus


def test_a_limit_the_operator_widened_lets_the_gain_through(fake_robot_factory):
    fake = fake_robot_factory()
    worker = RobotWorker(str(fake.link), confirm=False, realtime=False, limits={"ankle_tilt.p": (0.0, 2.0)})
    out = worker.evaluate(_walk_ctx({"ankle_tilt.p": 1.8, "ankle_tilt.d": 0.05}, on_spot_s=0.5, forward_s=0.5))
    assert out["components"]["sim_seconds"] > 0.0  # it walked


@pytest.mark.parametrize("text, match", [("ankle_tilt.p=0:x", "NAME=LO:HI"), ("ankle_tilt.p=2:1", "NAME=LO:HI"),
                                         ("ankle_tilt.p=0:inf", "NAME=LO:HI"), ("knee.p=0:1", "no scenario")])
def test_a_bad_limit_is_refused_at_start(text, match):
    from simreal.workers.robot.limits import parse_limit

    with pytest.raises(ValueError, match=match):
        parse_limit(text)
    assert parse_limit("ankle_tilt.p=0:2.5") == ("ankle_tilt.p", (0.0, 2.5))


def test_a_worker_stopped_before_the_walk_hands_the_trial_back_and_nothing_moves(fake_robot_factory):
    from simreal.broker.worker_loop import TrialNotStarted

    fake = fake_robot_factory("--backend", "simple")
    worker = RobotWorker(str(fake.link), confirm=False)
    worker.stop.set()  # SIGINT while the pull was in flight (on_signal outside a trial sets only `stop`)
    with pytest.raises(TrialNotStarted):
        worker.evaluate(_ctx({"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.05}))
    assert not worker.in_trial
    out = fake.stop()
    assert re.search(r"\b0 requests\b", out), out


def test_watchdog_trips_when_the_imu_goes_silent(fake_robot_factory):
    fake = fake_robot_factory("--backend", "simple")
    plant = SerialPlant(Cm730Driver.open(str(fake.link)), safe_state="torque-off", ramp_s=0.05, settle_s=0.05,
                        start_pose=np.zeros(N_JOINTS))
    try:
        plant.reset()
        for _ in range(20):
            plant.write(JointCommand(np.zeros(N_JOINTS)))
            plant.read()
        os.kill(fake.proc.pid, signal.SIGSTOP)  # the board stops answering, the port stays open
        t0 = time.monotonic()
        with pytest.raises(PlantFault, match="no valid IMU packet from the CM730 for 1[0-9][0-9] ms"):
            for _ in range(100):
                plant.write(JointCommand(np.zeros(N_JOINTS)))
                plant.read()
        assert time.monotonic() - t0 < 0.5
        assert plant.stopped
    finally:
        os.kill(fake.proc.pid, signal.SIGCONT)
        plant.close()


class _CorruptingTransport(LoopbackTransport):
    """Flips the last byte of every reply after `after` writes: each status fails its checksum."""

    def __init__(self, robot, after: int) -> None:
        super().__init__(robot)
        self.after = after
        self.writes = 0

    def write(self, data: bytes) -> int:
        self.writes += 1
        before = len(self._rx)
        n = super().write(data)
        if self.writes > self.after and len(self._rx) > before:
            self._rx[-1] ^= 0xFF
        return n


def test_repeated_checksum_errors_halt_the_trial():
    robot = build_robot("simple")
    transport = _CorruptingTransport(robot, after=10**9)
    plant = SerialPlant(Cm730Driver(transport, timeout=0.001), safe_state="torque-off", clock=EmulatedClock(robot),
                        start_pose=np.zeros(N_JOINTS), ramp_s=0.05, settle_s=0.05)
    plant.reset()
    transport.after = transport.writes
    with pytest.raises(PlantFault, match="checksum errors in 5 consecutive cycles"):
        for _ in range(50):
            plant.write(JointCommand(np.zeros(N_JOINTS)))
            plant.read()
    assert plant.stopped
    # the safe stop went out: every servo limp (sync writes carry no reply to corrupt)
    assert not any(robot.bus.servo(sid).torque_enabled for sid in range(1, 21))


class _Operator:
    """input() of an operator who presses Enter `answers` times, then is gone (EOF): records each prompt."""

    def __init__(self, answers: int = 0) -> None:
        self.answers, self.prompts = answers, []

    def __call__(self, prompt: str) -> str:
        self.prompts.append(prompt)
        if len(self.prompts) > self.answers:
            raise EOFError
        return ""


def test_the_operator_confirms_the_trial_in_hand_seeing_its_gains_and_a_reset_after_a_fall(tmp_path):
    from simreal.broker.worker_loop import TrialNotStarted

    link = tmp_path / "tty"
    link.touch()  # the port exists (never opened: no prompt below is answered)
    operator, said = _Operator(), []
    worker = RobotWorker(str(link), confirm=True, input_fn=operator, say=said.append)
    for _ in range(3):  # pulls, empty while the optimizer decides: nobody is asked to confirm no trial
        worker.on_ready()
    refused = {"ankle_tilt.p": 9.0, "ankle_tilt.d": 0.0}  # refused before the port opened: nothing asked
    with pytest.raises(TrialFailed):
        worker.evaluate(_ctx(refused))
    assert operator.prompts == []
    worker.needs_reset = "the robot fell (t=1.2 s: |fused pitch| 0.61 > 0.6 rad)"
    ctx = _ctx({"ankle_tilt.p": 0.25, "ankle_tilt.d": 0.125})
    ctx.task = {"scenario": "ankle2d", "sequence": {"on_spot_s": 1.5, "forward_s": 2.0}}
    with pytest.raises(TrialNotStarted, match="did not move"):  # no operator: handed back, nothing moved
        worker.evaluate(ctx)
    prompt = operator.prompts[-1]
    assert "fell" in prompt and "reset" in prompt, prompt
    # what the operator confirms: this trial, its study, its gains, its walk
    for shown in ("t1", "study s", "ankle_tilt.p = 0.25", "ankle_tilt.d = 0.125", "walk of 3.5 s"):
        assert shown in prompt, (shown, prompt)
    assert worker.no_operator and worker.stop.is_set() and worker.needs_reset  # the reset is still owed
    assert any("stdin is closed" in line for line in said), said
    assert worker.summary().startswith("0 trial(s): 0 walked (0 fell), 0 failed, 1 refused"), worker.summary()


def test_worker_waits_for_a_missing_port_and_leaves_on_stop(tmp_path):
    said = []
    port = tmp_path / "absent"
    worker = RobotWorker(str(port), confirm=False, say=said.append)
    # not ready, and why (serve() tells the broker and asks again); said to the operator once per wait
    assert worker.on_ready() == worker.on_ready() == f"waiting for the robot on {port}"
    assert said == [f"waiting for the robot on {port} ..."]
    port.write_text("")
    assert worker.on_ready() is None
    worker.stop.set()
    with pytest.raises(KeyboardInterrupt):
        worker.on_ready()


def test_a_broker_cancel_stops_the_walk_safely_and_reports_interrupted(fake_robot_factory):
    """ctx.cancelled set mid-walk (the broker no longer wants the attempt): safe stop, TrialInterrupted,
    and the worker asks for a reset before the next trial. The simple servo model stands in for the body."""
    from simreal.broker.worker_loop import TrialInterrupted

    fake = fake_robot_factory("--backend", "simple")
    worker = RobotWorker(str(fake.link), confirm=False, safe_state="torque-off", realtime=False)
    ctx = _ctx({"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.0})
    ctx.task = {"scenario": "ankle2d", "sequence": {"on_spot_s": 3.0, "forward_s": 0.0}}
    threading.Timer(2.0, ctx.cancelled.set).start()  # ≈ 1 s of power-up, ramp and settle, then walking
    t0 = time.monotonic()
    with pytest.raises(TrialInterrupted, match="cancelled by the broker"):
        worker.evaluate(ctx)
    assert time.monotonic() - t0 < 2.5
    assert worker.needs_reset and not worker.stop.is_set()  # a cancel does not end the worker
    driver = Cm730Driver.open(str(fake.link), timeout=0.05)
    try:
        assert driver.read(13, 24, 1) == b"\x00"  # torque off: the safe state
    finally:
        driver.close()


def _walk_ctx(params: dict, on_spot_s: float = 1.0, forward_s: float = 1.0) -> TrialContext:
    ctx = _ctx(params)
    ctx.bounds = {"ankle_tilt.p": (0.0, 40.0), "ankle_tilt.d": (0.0, 0.3)}  # a study that lets it fall
    ctx.task = {"scenario": "ankle2d", "sequence": {"on_spot_s": on_spot_s, "forward_s": forward_s}}
    return ctx


def test_after_a_fall_the_worker_asks_for_a_reset_before_the_next_trial(fake_robot_factory):
    from simreal.broker.worker_loop import TrialNotStarted

    fake = fake_robot_factory()
    operator, said = _Operator(answers=1), []
    worker = RobotWorker(str(fake.link), confirm=True, input_fn=operator, realtime=False, say=said.append,
                         limits={"ankle_tilt.p": (0.0, 40.0)})  # the operator allows a gain that falls
    worker.on_ready()
    out = worker.evaluate(_walk_ctx({"ankle_tilt.p": 30.0, "ankle_tilt.d": 0.0}))
    assert out["fell"] and out["components"]["safe_state_reached"] == 1.0
    assert "ready" in operator.prompts[0] and "ankle_tilt.p = 30" in operator.prompts[0], operator.prompts
    # one line for the walked trial: its cost and that it fell
    assert any(line.startswith("real trial t1 walked: cost ") and "fell (" in line for line in said), said
    worker.on_ready()
    with pytest.raises(TrialNotStarted):  # the second prompt goes unanswered: nothing moves
        worker.evaluate(_walk_ctx({"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.0}))
    assert len(operator.prompts) == 2 and "fell" in operator.prompts[-1] and "reset" in operator.prompts[-1]
    assert worker.summary() == "1 trial(s): 1 walked (1 fell), 0 failed", worker.summary()


def test_after_a_watchdog_fault_the_worker_asks_for_a_reset_before_the_next_trial(fake_robot_factory):
    from simreal.broker.worker_loop import TrialNotStarted

    fake = fake_robot_factory("--backend", "simple")
    operator, said = _Operator(answers=1), []
    worker = RobotWorker(str(fake.link), confirm=True, input_fn=operator, realtime=False, say=said.append)
    threading.Timer(2.0, os.kill, (fake.proc.pid, signal.SIGSTOP)).start()  # the board goes silent mid-walk
    try:
        with pytest.raises(TrialFailed, match="no valid IMU packet"):
            worker.evaluate(_walk_ctx({"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.0}, on_spot_s=5.0))
    finally:
        os.kill(fake.proc.pid, signal.SIGCONT)
    assert any(line.startswith("real trial t1 failed: ") for line in said), said
    with pytest.raises(TrialNotStarted):
        worker.evaluate(_walk_ctx({"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.0}))
    prompts = operator.prompts
    assert "failed" in prompts[-1] and "watchdog" in prompts[-1] and "reset" in prompts[-1], prompts
    assert worker.summary() == "1 trial(s): 0 walked (0 fell), 1 failed", worker.summary()  # not "walked"


def test_a_second_signal_during_the_safe_stop_ends_it_where_it_is(fake_robot_factory):
    """Real SIGINTs to this process, handled as `simreal worker robot` does: the first stops the walk
    safely (a 1 s crouch), the second, 0.3 s into the crouch, ends it there with the servos holding their
    last goal (torque on) — it does not start the crouch again, nor make them limp."""
    fake = fake_robot_factory("--backend", "simple")
    worker = RobotWorker(str(fake.link), confirm=False, realtime=False)
    previous = signal.signal(signal.SIGINT, lambda signum, frame: worker.on_signal(signum))
    sent: list[float] = []

    def interrupt(delay: float) -> None:
        time.sleep(delay)
        sent.append(time.monotonic())
        os.kill(os.getpid(), signal.SIGINT)

    first = threading.Thread(target=interrupt, args=(2.0,))  # ≈ 1 s of power-up, ramp and settle: walking
    second = threading.Thread(target=interrupt, args=(2.3,))
    first.start()
    second.start()
    try:
        with pytest.raises(KeyboardInterrupt):
            worker.evaluate(_walk_ctx({"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.0}, on_spot_s=5.0))
        ended = time.monotonic()
    finally:
        first.join()
        second.join()
        signal.signal(signal.SIGINT, previous)
    assert len(sent) == 2 and ended - sent[1] < 0.5, (sent, ended)  # the crouch's other 0.7 s were not waited
    assert worker.stop.is_set() and not worker.in_trial
    driver = Cm730Driver.open(str(fake.link), timeout=0.05)
    try:
        assert driver.read(13, 24, 1) == b"\x01"  # torque still on: the servos hold the last goal
    finally:
        driver.close()


def test_the_robot_worker_command_refuses_a_bad_limit(capsys):
    from simreal.cli.main import main

    assert main(["worker", "robot", "--port", "/nonexistent", "--limit", "ankle_tilt.p=1"]) == 2
    assert "error: --limit 'ankle_tilt.p=1'" in capsys.readouterr().err


class _BrokenProgress(TrialContext):
    """A context whose progress callback fails mid-walk, as a bug in the worker's code would."""

    def progress(self, fraction: float, message: str | None = None) -> None:
        if fraction > 0.2:
            raise RuntimeError("a bug in a progress callback")


def test_an_unexpected_error_mid_walk_stops_safely_and_asks_for_a_reset(fake_robot_factory):
    from simreal.broker.worker_loop import TrialNotStarted

    fake = fake_robot_factory()
    operator = _Operator(answers=1)
    worker = RobotWorker(str(fake.link), confirm=True, input_fn=operator, realtime=False)
    worker.on_ready()
    ctx = _walk_ctx({"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.0}, on_spot_s=3.0)
    broken = _BrokenProgress(**{k: getattr(ctx, k) for k in ("trial_id", "study", "fidelity", "attempt", "params",
                                                             "bounds", "repeats", "seed", "task")})
    with pytest.raises(RuntimeError, match="a bug"):
        worker.evaluate(broken)
    with pytest.raises(TrialNotStarted):  # the robot moved and stopped somewhere: the operator must look first
        worker.evaluate(_walk_ctx({"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.0}))
    prompts = operator.prompts
    assert len(prompts) == 2 and "unexpected error" in prompts[-1] and "reset" in prompts[-1], prompts


class _SometimesCorrupting(LoopbackTransport):
    """Flips the last byte of the replies to every other request that has replies, once armed."""

    def __init__(self, robot) -> None:
        super().__init__(robot)
        self.armed = False
        self.answered = 0

    def write(self, data: bytes) -> int:
        before = len(self._rx)
        n = super().write(data)
        if self.armed and len(self._rx) > before:
            self.answered += 1
            if self.answered % 2:
                self._rx[-1] ^= 0xFF
        return n


def test_checksum_errors_that_are_not_consecutive_do_not_halt_the_trial():
    """The watchdog counts consecutive bad cycles: a line that garbles every other cycle's last status walks
    on (each servo answers at least every 20 ms), where five bad cycles in a row halt it (above)."""
    robot = build_robot("simple")
    transport = _SometimesCorrupting(robot)
    plant = SerialPlant(Cm730Driver(transport, timeout=0.001), safe_state="torque-off", clock=EmulatedClock(robot),
                        start_pose=np.zeros(N_JOINTS), ramp_s=0.05, settle_s=0.05)
    plant.reset()
    seen = plant.driver.checksum_errors
    transport.armed = True
    for _ in range(50):
        plant.write(JointCommand(np.zeros(N_JOINTS)))
        plant.read()
    assert plant.driver.checksum_errors - seen >= 20  # the errors were there, ≈ one every other cycle
    assert not plant.stopped


@pytest.mark.parametrize("alarm", [0x20, 0x04, 0x01], ids=["overload", "overheating", "input-voltage"])
def test_a_servo_reporting_hardware_trouble_mid_walk_halts_the_trial(alarm):
    robot = build_robot("simple")
    plant = SerialPlant(Cm730Driver(LoopbackTransport(robot), timeout=0.001), safe_state="torque-off",
                        clock=EmulatedClock(robot), start_pose=np.zeros(N_JOINTS), ramp_s=0.05, settle_s=0.05)
    plant.reset()
    for _ in range(5):
        plant.write(JointCommand(np.zeros(N_JOINTS)))
        plant.read()
    robot.bus.servo(13).alarm = alarm  # from now on every status of servo 13 carries the alarm bit
    with pytest.raises(PlantFault, match="servo 13"):
        for _ in range(5):
            plant.write(JointCommand(np.zeros(N_JOINTS)))
            plant.read()
    assert plant.stopped
    assert not any(robot.bus.servo(sid).torque_enabled for sid in range(1, 21))  # torque off: the safe state


@pytest.mark.parametrize("sequence, limits, match", [
    ({"on_spot_s": 40.0, "forward_s": 1.0}, WalkLimits(), r"takes 41 s, more than this robot's --max-walk-s 30"),
    ({"on_spot_s": 1.0, "forward_s": 20.0}, WalkLimits(), r"goes 6 m forward \(0.3 m/s for 20 s\), more than "
                                                          r"this robot's --max-distance-m 3"),
    ({"on_spot_s": 3.0, "forward_s": 7.0}, WalkLimits(max_walk_s=9.5), r"takes 10 s"),  # the paper's walk, a
    ({"on_spot_s": 3.0, "forward_s": 7.0}, WalkLimits(max_distance_m=2.0), r"goes 2.1 m forward"),  # tighter lab
])
def test_a_walk_longer_or_farther_than_the_robots_limits_is_failed_before_anything_moves(fake_robot_factory,
                                                                                         sequence, limits, match):
    """The study's task sets the walk (up to 300 s per phase): the robot PC bounds it, as it bounds the gains.
    Not a refusal of the gains (the safe set would keep good gains out): a failure, and no reset asked."""
    fake = fake_robot_factory("--backend", "simple")
    worker = RobotWorker(str(fake.link), confirm=False, walk_limits=limits)
    ctx = _walk_ctx({"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.05}, **sequence)
    with pytest.raises(TrialFailed, match=match) as caught:
        worker.evaluate(ctx)
    assert "the robot did not move" in str(caught.value) and not str(caught.value).startswith(REFUSED_PREFIX)
    out = fake.stop()
    assert re.search(r"\b0 requests\b", out), out  # not one packet arrived at the bus
    assert worker.needs_reset is None


def test_the_papers_walk_is_within_the_default_walk_limits():
    from simreal.workers.gait.scenarios import get_scenario

    for name in ("ankle2d", "arm_ankle4d"):
        assert WalkLimits().problem(get_scenario(name).sequence) is None


def test_an_operators_stop_mid_walk_says_at_the_robot_how_the_study_goes_on(fake_robot_factory):
    """SIGINT mid-walk: the trial is interrupted, never re-run by itself, and the optimizer waits for an operator's
    retry or abandon; the robot worker's own line says so (only the optimizer's log did)."""
    from simreal.broker.worker_loop import TrialInterrupted

    fake = fake_robot_factory("--backend", "simple")
    said: list[str] = []
    worker = RobotWorker(str(fake.link), confirm=False, safe_state="torque-off", realtime=False, say=said.append)
    ctx = _ctx({"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.0})
    ctx.task = {"scenario": "ankle2d", "sequence": {"on_spot_s": 3.0, "forward_s": 0.0}}
    threading.Timer(2.0, worker.on_signal, args=(signal.SIGINT,)).start()  # as the handler would, mid-walk
    with pytest.raises(TrialInterrupted, match="stopped by SIGINT"):
        worker.evaluate(ctx)
    line = next(text for text in said if text.startswith(f"real trial {ctx.trial_id} interrupted: stopped by SIGINT"))
    assert f"`simreal trials retry {ctx.trial_id}` walks it again" in line, said
    assert f"`simreal trials abandon {ctx.trial_id}`" in line and worker.stop.is_set()
