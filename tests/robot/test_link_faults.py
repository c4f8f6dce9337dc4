"""What reaches the robot, and what the operator is told, when things go wrong mid-trial: a non-finite
joint command (never a goal), the USB adapter pulled out during the walk or during the safe stop (the
fake robot killed: its pty master closes, the worker's port gets EIO), a stall of the machine during the
crouch, the walk's real-time priority, a low battery at power-up, and the robot worker's flags."""
from __future__ import annotations

import os
import subprocess
import sys
import threading

import numpy as np
import pytest

from simreal.workers.gait.joints import N_JOINTS, SERVO_IDS
from simreal.workers.gait.plant import CONTROL_DT, JointCommand
from simreal.workers.gait.scenarios import get_scenario
from simreal.workers.robot import registers as reg
from simreal.workers.robot.direct import EmulatedClock, LoopbackTransport
from simreal.workers.robot.driver import Cm730Driver
from simreal.workers.robot.emulated import build_robot
from simreal.workers.robot.real_trial import walk_real
from simreal.workers.robot.serial_plant import PlantFault, PlantInterrupted, SerialPlant

SCENARIO = get_scenario("ankle2d").with_sequence(on_spot_s=3.0, forward_s=1.0)
PARAMS = {"ankle_tilt.p": 0.2, "ankle_tilt.d": 0.0}


def _goal(driver: Cm730Driver, sid: int) -> int:
    lo, hi = driver.read(sid, reg.MX_GOAL_POSITION, 2)
    return lo | hi << 8


@pytest.mark.parametrize("bad", ["position", "stiffness"])
def test_a_non_finite_joint_command_never_reaches_the_servos(fake_robot_factory, bad):
    """NaN became goal tick 0 (half a turn from the pose: int(NaN) & 0xFF) and went out; a NaN stiffness
    a bare ValueError from bytes(). Either must stop the trial safely and write nothing."""
    fake = fake_robot_factory("--backend", "simple")
    plant = SerialPlant(Cm730Driver.open(str(fake.link)), safe_state="torque-off", ramp_s=0.05, settle_s=0.05,
                        start_pose=np.zeros(N_JOINTS))
    try:
        plant.reset()
        plant.write(JointCommand(np.full(N_JOINTS, 0.1)))
        plant.read()
        before = {sid: _goal(plant.driver, sid) for sid in SERVO_IDS}
        positions, stiffness = np.full(N_JOINTS, 0.1), np.ones(N_JOINTS)
        (positions if bad == "position" else stiffness)[13] = np.nan
        with pytest.raises(PlantFault, match="not finite"):
            plant.write(JointCommand(positions, stiffness))
        assert plant.stopped and plant.safe_state_reached
        assert {sid: _goal(plant.driver, sid) for sid in SERVO_IDS} == before
        assert plant.driver.read(SERVO_IDS[13], reg.MX_P_GAIN, 1) == bytes((reg.MX_DEFAULT_P_GAIN,))
    finally:
        plant.close()


def test_the_adapter_pulled_mid_walk_says_the_robot_is_not_in_its_safe_state(fake_robot_factory):
    fake = fake_robot_factory("--backend", "simple")
    with pytest.raises(PlantFault) as info:
        walk_real(SCENARIO, PARAMS, str(fake.link), progress=lambda f: fake.kill(), realtime=False)
    text = str(info.value)
    assert "serial link lost" in text
    assert "did not reach the robot" in text, text  # the servos hold their last goal, torque on


def test_the_adapter_pulled_during_the_safe_stop_is_not_reported_as_a_safe_state(fake_robot_factory):
    """Ctrl-C, then the cable out 0.3 s into the 1 s crouch: the interrupted trial's reason said "robot in
    its safe state (crouch)" although the crouch never got there."""
    fake = fake_robot_factory("--backend", "simple")
    interrupt = threading.Event()
    killer = threading.Timer(0.3, fake.kill)

    def at_one_second(fraction: float) -> None:
        if not interrupt.is_set():
            interrupt.set()
            killer.start()

    try:
        with pytest.raises(PlantInterrupted) as info:
            walk_real(SCENARIO, PARAMS, str(fake.link), interrupt=interrupt, progress=at_one_second,
                      realtime=False)
    finally:
        killer.join()
    text = str(info.value)
    assert "robot in its safe state" not in text, text
    assert "did not reach the robot" in text, text


class _StallingClock(EmulatedClock):
    """The emulated robot's clock, with the machine stalled for `stall` periods at one sleep (the process
    descheduled, swapping): the robot's time goes on, the caller's loop does not."""

    def __init__(self, robot) -> None:
        super().__init__(robot)
        self.stall_at: int | None = None
        self.stall = 0
        self.sleeps = 0

    def sleep_until(self, t: float) -> None:
        super().sleep_until(t)
        self.sleeps += 1
        if self.stall_at is not None and self.sleeps == self.stall_at:
            super().sleep_until(t + self.stall * CONTROL_DT)


class _TimedDriver(Cm730Driver):
    def __init__(self, transport, clock, **kw) -> None:
        super().__init__(transport, **kw)
        self.clock = clock
        self.writes: list[tuple[float, np.ndarray]] = []

    def write_cycle(self, goals, gains) -> None:
        self.writes.append((self.clock.now(), np.array(goals, float)))
        super().write_cycle(goals, gains)


def test_a_stall_during_the_crouch_does_not_send_the_rest_of_it_in_a_burst():
    """The crouch caught up with its schedule after a stall: 30 goals in one instant, i.e. 30 % of the way
    to the crouch at once. As the cycle does (`_cycle`), it goes on from where it was instead."""
    robot = build_robot("simple")
    clock = _StallingClock(robot)
    driver = _TimedDriver(LoopbackTransport(robot), clock, timeout=0.001)
    plant = SerialPlant(driver, clock=clock, start_pose=np.zeros(N_JOINTS), ramp_s=0.05, settle_s=0.05)
    plant.reset()
    start = len(driver.writes)
    clock.stall_at, clock.stall = clock.sleeps + 20, 30  # 0.2 s into the crouch, 0.3 s lost
    plant.safe_stop()
    assert plant.safe_state_reached
    crouch = driver.writes[start:]
    assert len(crouch) == 100
    times = np.array([t for t, _ in crouch])
    assert np.diff(times).min() >= CONTROL_DT - 1e-9, np.diff(times)  # one goal per period, no burst
    steps = np.abs(np.diff(np.array([g for _, g in crouch]), axis=0)).max(axis=1)
    assert steps.max() <= steps[:19].max() + 1


def test_the_walk_gives_the_thread_back_its_own_real_time_priority():
    """`simreal worker robot` runs every thread at SCHED_FIFO 5 (cli.py: no priority inversion through the
    GIL); each walk raised its thread to 20 and then dropped it to SCHED_OTHER for good."""
    from simreal.workers.robot.realtime import BACKGROUND_PRIORITY, enter_realtime, realtime

    seen: dict[str, object] = {}

    def thread() -> None:
        ok, message = enter_realtime(BACKGROUND_PRIORITY)
        if not ok:
            seen["skip"] = message
            return
        with realtime(True) as entered:
            seen["inside"] = entered, os.sched_getparam(0).sched_priority
        seen["after"] = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority

    t = threading.Thread(target=thread)
    t.start()
    t.join()
    if "skip" in seen:
        pytest.skip(str(seen["skip"]))
    assert seen["inside"] == (True, 20)
    assert seen["after"] == (os.SCHED_FIFO, BACKGROUND_PRIORITY)


def _realtime_permitted() -> bool:
    from simreal.workers.robot.realtime import enter_realtime, leave_realtime

    out: list[bool] = []

    def probe() -> None:
        out.append(enter_realtime(1)[0])
        leave_realtime()

    t = threading.Thread(target=probe)
    t.start()
    t.join()
    return out[0]


def test_the_crouch_after_a_stop_runs_at_the_walks_real_time_priority(fake_robot_factory, monkeypatch):
    """A walk stopped by Ctrl-C crouched after `walk_real` had left its real-time section: at normal
    priority, behind two simulations on the machine's two cores."""
    if not _realtime_permitted():
        pytest.skip("no real-time scheduling here")
    fake = fake_robot_factory("--backend", "simple")
    interrupt = threading.Event()
    policies: list[int] = []
    original = SerialPlant.safe_stop

    def recording_stop(self) -> None:  # the real safe stop; notes the policy it runs at
        policies.append(os.sched_getscheduler(0))
        original(self)

    monkeypatch.setattr(SerialPlant, "safe_stop", recording_stop)
    raised: list[BaseException] = []

    def walk() -> None:  # its own thread: the policy is per thread
        try:
            walk_real(SCENARIO, PARAMS, str(fake.link), interrupt=interrupt, progress=lambda f: interrupt.set())
        except BaseException as exc:  # noqa: BLE001 - checked below
            raised.append(exc)

    t = threading.Thread(target=walk)
    t.start()
    t.join(30)
    assert len(raised) == 1 and isinstance(raised[0], PlantInterrupted), raised
    assert policies and all(p == os.SCHED_FIFO for p in policies), policies


@pytest.mark.parametrize("flag, value", [("--baud", "0"), ("--baud", "-9600"), ("--max-trials", "0"),
                                         ("--max-walk-s", "nan"), ("--max-distance-m", "0")])
def test_the_robot_worker_command_refuses_a_bad_number(tmp_path, flag, value):
    """--baud 0 is the tty's hang-up (B0), a negative baud failed every trial at the port, --max-trials 0
    served nothing: each an error at start, before the worker waits for a broker (nothing listens here)."""
    proc = subprocess.run([sys.executable, "-m", "simreal.cli", "worker", "robot", "--port", str(tmp_path / "tty"),
                           "--connect", "tcp/127.0.0.1:9", "--no-realtime", flag, value],
                          capture_output=True, text=True, timeout=20)
    assert proc.returncode == 2, (proc.returncode, proc.stderr)
    assert f"error: {flag}" in proc.stderr


def test_a_low_battery_at_power_up_is_not_called_a_silent_board():
    """The CM730 answered the power write with its input-voltage bit; the fault said it "does not answer",
    sending the operator to the cables instead of the battery."""
    robot = build_robot("simple")
    robot.bus.cm730.alarm = 0x01  # input voltage
    plant = SerialPlant(Cm730Driver(LoopbackTransport(robot), timeout=0.001), clock=EmulatedClock(robot),
                        start_pose=np.zeros(N_JOINTS))
    with pytest.raises(PlantFault) as info:
        plant.reset()
    assert "input voltage" in str(info.value)
    assert "does not answer" not in str(info.value), str(info.value)
    assert not any(robot.bus.servo(sid).torque_enabled for sid in SERVO_IDS)


def test_a_port_this_user_may_not_use_is_an_error_at_start_not_a_failed_trial_each(tmp_path):
    """A robot PC's user outside the port's group (dialout): each trial failed at the port until the robot
    stood down after five. A real pty slave with no permissions; as root the worker runs without the
    capability to override them (root may otherwise open anything)."""
    import shutil

    command = [sys.executable, "-m", "simreal.cli", "worker", "robot", "--connect", "tcp/127.0.0.1:9", "--no-realtime"]
    if os.geteuid() == 0:
        if shutil.which("setpriv") is None:
            pytest.skip("root without setpriv (util-linux): cannot run the worker without CAP_DAC_OVERRIDE")
        command = ["setpriv", "--bounding-set", "-dac_override,-dac_read_search", "--inh-caps", "-all", *command]
    master, slave = os.openpty()
    try:
        port = os.ttyname(slave)
        os.chmod(port, 0)
        proc = subprocess.run([*command, "--port", port], capture_output=True, text=True, timeout=30, cwd=tmp_path)
    finally:
        os.close(slave)
        os.close(master)
    assert proc.returncode == 2, (proc.returncode, proc.stdout, proc.stderr)
    assert proc.stderr.startswith(f"error: serial port {port}: this user may not read and write it"), proc.stderr
