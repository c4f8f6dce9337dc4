"""`SerialPlant`: the gait's `Plant` on the robot's CM730 over the serial driver, paced at 100 Hz.

One cycle: `read()` waits for the cycle's start on an absolute schedule t_k = t_0 + k·CONTROL_DT, does
the bulk read, runs the attitude filter on the IMU (gyro + accelerometer → q) and returns the sensor
state; `write()` sends the joint targets and stiffness as one SYNC_WRITE (goal ticks, P = 32·stiffness).

Safety (enforced here, whatever the controller does):
- watchdog: no valid IMU block for `imu_timeout_s` (100 ms; also when the loop itself stalled as long), a
  servo silent as long, status errors that mean hardware trouble (voltage, overheating, overload),
  checksum errors in `max_bad_cycles` consecutive cycles, or a dead port → `safe_stop()`, then
  `PlantFault(reason)`;
- `interrupt` (an Event set by SIGINT/SIGTERM or a broker cancel) → `safe_stop()`, then
  `PlantInterrupted(reason)` at the next cycle;
- `safe_stop()`: "crouch" ramps to a crouch over `crouch_s` from the last goal written and holds it with
  torque; "torque-off" makes every servo limp. Before the trial has switched the torque on (the servos
  booting) it only writes torque off: a goal written to a limp Dynamixel switches its torque on and
  drives it there from wherever the robot lies. It never raises an Exception, and it runs once per
  trial: a second call (a fault raises after its stop, and the walk's handler stops again) does
  nothing, and a second Ctrl-C during the crouch ends it where it is (the servos hold their last goal)
  instead of starting it again. The crouch keeps one goal per period after a stall of the machine (a
  burst of the goals it missed would be a jump). When the stop does not reach the robot (the link is
  gone) the fault's or interrupt's reason says so (`safe_state_note`): its servos may still hold their
  last goal with torque on;
- the stand-up takes over from the present positions only when two consecutive complete readings agree
  (`_take_over`): a corrupted status whose checksum still holds is not the first goal of a servo; and only
  when the accelerometer reads gravity (within the filter's tolerance) while the robot is held;
- a non-finite joint target or stiffness is never turned into a goal (int(NaN) & 0xFF is tick 0, half
  a turn away): the plant stops safely and raises `PlantFault`.
"""
from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from simreal.workers.gait.fused import fused_angles
from simreal.workers.gait.joints import JOINT_INDEX, JOINT_NAMES, N_JOINTS
from simreal.workers.gait.plant import CONTROL_DT, JointCommand, SensorState
from simreal.workers.robot import protocol1 as p1
from simreal.workers.robot import registers as reg
from simreal.workers.robot.attitude import G, AttitudeFilter
from simreal.workers.robot.driver import Cm730Driver, CycleReading, LinkError, LinkTimeout

SAFE_STATES = ("crouch", "torque-off")
HARDWARE_ERRORS = 0x01 | 0x04 | 0x20  # input voltage, overheating, overload
TAKE_OVER_TOLERANCE_RAD = 0.05  # two readings 10 ms apart of a held robot: 5 rad/s apart is no held robot


class PlantFault(Exception):
    """The plant stopped the robot for a safety reason (watchdog, link, servo error)."""


class NotUpright(PlantFault):
    """The robot did not stand upright after standing up: nothing walked; reset it and try again."""


class PlantInterrupted(Exception):
    """The plant stopped the robot because it was asked to (Ctrl-C, SIGTERM, cancel)."""


def crouch_pose(extension: float = 0.4) -> np.ndarray:
    """Both legs bent to leg extension η (REFERENCE.md §4: α = −acos(1 − η), hip pitch = ankle pitch
    = α, knee = −2α), everything else at zero: low centre of mass, knees forward."""
    alpha = -np.arccos(1.0 - extension)
    q = np.zeros(N_JOINTS)
    for side in ("left", "right"):
        q[JOINT_INDEX[f"{side}_hip_pitch"]] = alpha
        q[JOINT_INDEX[f"{side}_knee"]] = -2 * alpha
        q[JOINT_INDEX[f"{side}_ankle_pitch"]] = alpha
    return q


class RealTimeClock:
    def now(self) -> float:
        return time.monotonic()

    def sleep_until(self, t: float) -> None:
        delay = t - time.monotonic()
        if delay > 0:
            time.sleep(delay)


@dataclass
class PlantStats:
    cycles: int = 0
    late_cycles: int = 0  # cycles that began more than one period behind schedule
    missing_imu: int = 0
    cycle_starts: list[float] | None = None


class SerialPlant:
    def __init__(
        self,
        driver: Cm730Driver,
        calibration: reg.ServoCalibration = reg.DEFAULT_CALIBRATION,
        safe_state: str = "crouch",
        clock=None,
        start_pose: np.ndarray | None = None,
        attitude: AttitudeFilter | None = None,
        imu_timeout_s: float = 0.1,
        max_bad_cycles: int = 5,
        ramp_s: float = 0.5,
        settle_s: float = 0.5,
        ready_tilt_rad: float = 0.1,
        crouch_s: float = 1.0,
        boot_s: float = 1.0,
        interrupt: threading.Event | None = None,
        record_cycles: bool = False,
    ) -> None:
        if safe_state not in SAFE_STATES:
            raise ValueError(f"safe state {safe_state!r}: use one of {', '.join(SAFE_STATES)}")
        self.driver = driver
        self.calibration = calibration
        self.safe_state = safe_state
        self.clock = clock or RealTimeClock()
        if start_pose is None:
            from simreal.workers.sim.pybullet_plant import default_initial_positions

            start_pose = default_initial_positions()
        self.start_pose = np.asarray(start_pose, float)
        self.filter = attitude or AttitudeFilter()
        self.imu_timeout_s = imu_timeout_s
        self.max_bad_cycles = max_bad_cycles
        self.ramp_s, self.settle_s, self.crouch_s = ramp_s, settle_s, crouch_s
        self.ready_tilt_rad = ready_tilt_rad
        self.boot_s = boot_s  # how long servos may stay silent after the power write
        self.interrupt = interrupt or threading.Event()
        self.interrupt_reason = "interrupted"
        self.stats = PlantStats(cycle_starts=[] if record_cycles else None)
        self.stopped = False
        self.safe_state_reached = False
        self.safe_stop_error: str | None = None  # why the safe stop did not reach the robot
        self._stop_started = False  # safe_stop() runs once per trial
        self._torque_on = False  # switched on by this trial's reset(); until then nothing but torque off
        self._positions = self.start_pose.copy()
        self._targets = self.start_pose.copy()
        self._next = 0.0
        self._t0 = 0.0
        self._last_imu = 0.0
        self._last_servo: dict[int, float] = {}
        self._bad_cycles = 0
        self._checksum_seen = 0
        self._gyro = np.zeros(3)

    # --- the Plant interface ----------------------------------------------------------------------

    def reset(self) -> SensorState:
        """Power the servos, take over from where the robot stands, ramp to the start pose, stand for
        `settle_s`, start the trial clock. The attitude filter starts from the accelerometer's tilt in
        the first reading, while the robot is still held, and runs through the ramp: the accelerometer
        of a robot that is moving onto its feet is no reference (measured: 0.04–0.2 rad off)."""
        self.stopped = False
        self.safe_state_reached = False
        self.safe_stop_error = None
        self._stop_started = False
        self._torque_on = False
        try:
            self.driver.set_dxl_power(True)
        except p1.ServoError as exc:  # it answered: low battery, not a cable to check
            raise PlantFault(f"CM730 (ID {reg.CM730_ID}) reports an error as it powers the servos: {exc}") from exc
        except (LinkTimeout, LinkError) as exc:
            raise PlantFault(f"CM730 (ID {reg.CM730_ID}) does not answer: {exc}") from exc
        now = self.clock.now()
        self._next = now + 2 * CONTROL_DT  # let the board bring the servos up
        self._last_imu = now
        self._last_servo = {sid: now + self.boot_s for sid in self.driver.servo_ids}  # booting: silent
        self._bad_cycles = 0
        self._checksum_seen = self.driver.checksum_errors
        reading = self._take_over()
        present = self._positions.copy()
        acc = self.driver.map.acc_from_block(reading.imu_block)
        gravity = float(np.linalg.norm(acc))
        if abs(gravity - G) > self.filter.acc_tolerance * G:
            # held still it must read gravity: else the tilt is unknown (a dead sensor reads 0, which the
            # filter takes for upright) and the filter, which trusts only |a| near g, would never correct it
            self._fault(f"the CM730's accelerometer reads |a| = {gravity:.2f} m/s² while the robot is held "
                        f"(gravity: {G} m/s²): its tilt is unknown; check the IMU and the --cm730 register map")
        self.filter.reset(acc)
        self.write(JointCommand(present, np.ones(N_JOINTS)))
        try:
            self.driver.set_torque(True)
        except (LinkTimeout, LinkError, p1.ServoError) as exc:
            self._fault(f"could not switch the servos' torque on: {exc}")
        self._torque_on = True
        ramp = max(1, round(self.ramp_s / CONTROL_DT))
        for k in range(1, ramp + 1):
            self._cycle()
            s = k / ramp
            self.write(JointCommand((1 - s) * present + s * self.start_pose, np.ones(N_JOINTS)))
        for _ in range(max(1, round(self.settle_s / CONTROL_DT))):
            self._cycle()
            self.write(JointCommand(self.start_pose, np.ones(N_JOINTS)))
        # a robot put down slightly off balance can end up leaning on its toes or heels (measured on the
        # emulated robot: 0.17 rad forward in ≈ 3 % of stand-ups); walking from there is not the trial
        tilt = fused_angles(self.filter.q)
        if max(abs(tilt.pitch), abs(tilt.roll)) > self.ready_tilt_rad:
            self._fault(f"the robot does not stand upright after standing up (fused pitch {tilt.pitch:+.2f}, "
                        f"roll {tilt.roll:+.2f} rad; limit {self.ready_tilt_rad} rad): reset it and try again",
                        NotUpright)
        self._t0 = self._next
        return self.read()

    def _take_over(self) -> CycleReading:
        """Cycle until two consecutive complete readings (IMU and every servo) agree on where the held robot
        stands, and return the last. The take-over's first goal is the present position: a single status whose
        checksum held over a corrupted position (1 in 256 corruptions do) would send that servo half a turn
        in one cycle. The watchdog ends the wait for silent devices; positions that keep jumping end it too."""
        ids = self.driver.servo_ids
        previous: np.ndarray | None = None
        deadline: float | None = None  # counted from the first complete reading
        while True:
            reading = self._cycle()
            if reading.imu_block is None or len(reading.positions) < len(ids):
                continue  # the watchdog ends this (after boot_s + imu_timeout_s for servos)
            ticks = np.array([reading.positions[sid] for sid in ids])
            if previous is not None:
                jump = np.abs(ticks - previous)
                if jump.max() * reg.RAD_PER_TICK <= TAKE_OVER_TOLERANCE_RAD:
                    return reading
                if self.clock.now() >= deadline:
                    i = int(jump.argmax())
                    self._fault(f"servo {ids[i]}'s position does not settle while the robot is held "
                                f"({previous[i]} → {ticks[i]} ticks between readings): not taken over; check the "
                                "servo and its cable")
            else:
                deadline = self.clock.now() + self.imu_timeout_s
            previous = ticks

    def read(self) -> SensorState:
        reading = self._cycle()
        if reading.imu_block is not None:
            self._gyro = self.driver.map.gyro_from_block(reading.imu_block)
        gyro = self._gyro  # a missed IMU packet (the watchdog counts it): hold the last value
        return SensorState(
            t=round(self._next - CONTROL_DT - self._t0, 9),
            orientation=self.filter.q.copy(),
            gyro=gyro,
            joint_positions=self._positions.copy(),
            trunk_height=None,
            extra={"cycle_ms": (reading.t_done - reading.t_sent) * 1e3},
        )

    def write(self, command: JointCommand) -> None:
        if self.stopped:
            return  # after a safe stop the controller no longer moves the robot
        positions = np.asarray(command.positions, float)
        if positions.shape != (N_JOINTS,):
            raise ValueError(f"command.positions must have shape ({N_JOINTS},)")
        stiffness = np.broadcast_to(np.asarray(command.stiffness, float), (N_JOINTS,))
        if not (np.isfinite(positions).all() and np.isfinite(stiffness).all()):
            bad = [name for name, q, k in zip(JOINT_NAMES, positions, stiffness) if not np.isfinite(q + k)]
            self._fault(f"joint command not finite for {', '.join(bad)}: not sent")
        self._targets = positions
        goals = self.calibration.to_ticks(positions)
        gains = reg.stiffness_to_p_gain(stiffness)
        try:
            self.driver.write_cycle(goals, gains)
        except LinkError as exc:
            self._fault(f"serial link lost: {exc}")

    def safe_stop(self) -> None:
        """Bring the robot to its safe state, once per trial (the module docstring says why); never raises
        an Exception (the link may be dead already). A KeyboardInterrupt during the crouch (a second
        signal) goes through and leaves the servos at the last goal written."""
        if self._stop_started:
            return
        self._stop_started = True
        self.stopped = True
        try:
            if self.safe_state == "torque-off" or not self._torque_on:
                self.driver.set_torque(False)
            else:
                start, goal = self._targets.copy(), crouch_pose()
                gains = reg.stiffness_to_p_gain(np.ones(N_JOINTS))
                steps = max(1, round(self.crouch_s / CONTROL_DT))
                t = self.clock.now()
                for k in range(1, steps + 1):
                    s = k / steps
                    q = (1 - s) * start + s * goal
                    self.driver.write_cycle(self.calibration.to_ticks(q), gains)
                    self._targets = q  # the last goal the servos have
                    t += CONTROL_DT
                    if self.clock.now() > t:  # a stall: go on a period from now, not with a burst of goals
                        t = self.clock.now() + CONTROL_DT
                    self.clock.sleep_until(t)
            self.safe_state_reached = True
        except Exception as exc:  # noqa: BLE001 - a dead link: nothing more can be done from here
            self.safe_state_reached = False
            self.safe_stop_error = str(exc) or type(exc).__name__

    def safe_state_note(self) -> str:
        """What the safe stop achieved, for the reason of a fault or an interrupt."""
        if self.safe_state_reached:
            return f"robot in its safe state ({self.safe_state})"
        return (f"the safe stop ({self.safe_state}) did not reach the robot ({self.safe_stop_error or 'cut short'}): "
                "its servos may still hold their last goal with torque on")

    def close(self) -> None:
        self.driver.close()

    # --- one paced cycle with the watchdog ----------------------------------------------------------

    def _cycle(self):
        if self.interrupt.is_set():
            self.safe_stop()
            if not self.safe_state_reached:
                raise PlantInterrupted(f"{self.interrupt_reason}; {self.safe_state_note()}")
            raise PlantInterrupted(self.interrupt_reason)
        now = self.clock.now()
        if now > self._next + CONTROL_DT:
            self.stats.late_cycles += 1
            self._next = now  # do not try to catch up with a burst of cycles
        self.clock.sleep_until(self._next)
        start = self.clock.now()
        if self.stats.cycle_starts is not None:
            self.stats.cycle_starts.append(start)
        self._next += CONTROL_DT
        try:
            reading = self.driver.read_cycle()
        except LinkError as exc:
            self._fault(f"serial link lost: {exc}")
        self.stats.cycles += 1
        self._watchdog(reading, start)
        return reading

    def _watchdog(self, reading, now: float) -> None:
        for device_id, error in reading.errors.items():
            if error & HARDWARE_ERRORS:
                try:
                    p1.raise_for_status(device_id, error)
                except p1.ServoError as exc:
                    self._fault(str(exc))
        if reading.imu_block is None:
            self.stats.missing_imu += 1
        if now - self._last_imu >= self.imu_timeout_s - 1e-9:
            # With a packet in hand, the loop itself stalled (a starved or stopped process: Ctrl-Z): it walked
            # blind that long, and the attitude filter, which integrates one period per reading, missed that.
            stalled = "" if reading.imu_block is None else " (the 100 Hz loop was stalled)"
            self._fault(f"watchdog: no valid IMU packet from the CM730 for {(now - self._last_imu) * 1e3:.0f} "
                        f"ms{stalled}")
        if reading.imu_block is not None:
            self._last_imu = now
            acc = self.driver.map.acc_from_block(reading.imu_block)
            gyro = self.driver.map.gyro_from_block(reading.imu_block)
            self.filter.update(gyro, acc, CONTROL_DT)
        if reading.positions:
            ticks = np.array([reading.positions.get(sid, -1) for sid in self.driver.servo_ids])
            fresh = ticks >= 0  # a servo that did not answer keeps its last position
            self._positions[fresh] = self.calibration.to_radians(ticks)[fresh]
            for sid in reading.positions:
                self._last_servo[sid] = now
        for sid, last in self._last_servo.items():
            if now - last >= self.imu_timeout_s - 1e-9:
                self._fault(f"watchdog: no valid status from servo {sid} for {(now - last) * 1e3:.0f} ms")
        errors = self.driver.checksum_errors
        self._bad_cycles = self._bad_cycles + 1 if errors > self._checksum_seen else 0
        self._checksum_seen = errors
        if self._bad_cycles >= self.max_bad_cycles:
            self._fault(f"watchdog: checksum errors in {self._bad_cycles} consecutive cycles "
                        f"({errors} in all)")

    def _fault(self, reason: str, error: type[PlantFault] = PlantFault) -> None:
        self.safe_stop()
        if not self.safe_state_reached:
            reason = f"{reason}; {self.safe_state_note()}"
        raise error(reason)
