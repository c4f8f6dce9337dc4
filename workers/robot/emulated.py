"""The emulated robot: the fake bus's control tables coupled to a physics backend, one 10 ms tick at a time.

Each `tick()` (REFERENCE.md §7, §8):
1. reads every servo's goal position, P gain and torque enable from its control table and turns them into
   joint targets q* = calibration⁻¹(goal), stiffness = P / 32 (0 when torque is off);
2. delays the command by the gap's latency (whole control cycles), then steps the backend by CONTROL_DT;
3. writes the measured joint angles back as present-position ticks (quantized, 2π/4096), and the IMU as
   CM730 register counts: gyro = ω_body + b_g + N(0, σ_g), accelerometer = f_body + N(0, σ_a), where
   f = Rᵀ(a_trunk + (0, 0, g)) is the specific force and b_g a per-trial bias.

Power: writing 1 to the CM730's Dynamixel-power register is the emulation's "the operator has stood the
robot up": the world is reset to its start pose, the servos come up as after power-on (torque off, goal =
present position), and the robot is held (physics paused) until the host enables torque. Until the reset
is done the servos are silent, as booting servos are. On a real robot the same write is harmless when
the power is on already, so the worker's code is the same for both.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol

import numpy as np

from simreal.workers.gait.joints import N_JOINTS, SERVO_IDS
from simreal.workers.gait.plant import CONTROL_DT
from simreal.workers.robot import registers as reg
from simreal.workers.robot.fake_devices import Device, FakeBus, robot_bus


@dataclass
class BodyState:
    """True state of the emulated body after a step (before any sensor model)."""

    orientation: np.ndarray  # (w, x, y, z), body → world
    gyro: np.ndarray  # rad/s, body frame
    specific_force: np.ndarray  # m/s², body frame (what an ideal accelerometer reads)
    joint_positions: np.ndarray  # rad, joints.JOINTS order
    extra: dict


class Backend(Protocol):
    def reset(self) -> BodyState: ...

    def step(self, targets: np.ndarray, stiffness: np.ndarray) -> BodyState:
        """Apply targets with per-joint stiffness (0 = limp) and advance CONTROL_DT."""

    def close(self) -> None: ...


class SimpleServoBackend:
    """A rigid upright trunk on ideal first-order servos (time constant τ, scaled by stiffness).

    Honest only for what it models: protocol and timing tests of the serial side, where the gait's
    balance does not matter.
    """

    def __init__(self, tau: float = 0.03, start_pose: np.ndarray | None = None) -> None:
        self.tau = tau
        self.start = np.zeros(N_JOINTS) if start_pose is None else np.asarray(start_pose, float)
        self.q = self.start.copy()

    def _state(self) -> BodyState:
        return BodyState(np.array([1.0, 0, 0, 0]), np.zeros(3), np.array([0, 0, 9.81]), self.q.copy(), {})

    def reset(self) -> BodyState:
        self.q = self.start.copy()
        return self._state()

    def step(self, targets: np.ndarray, stiffness: np.ndarray) -> BodyState:
        alpha = 1.0 - np.exp(-CONTROL_DT * np.clip(stiffness, 0, None) / self.tau)
        self.q = self.q + alpha * (np.asarray(targets) - self.q)
        return self._state()

    def close(self) -> None:
        pass


@dataclass(frozen=True)
class SensorNoise:
    gyro_sigma: float = 0.0  # rad/s
    gyro_bias_sigma: float = 0.0  # rad/s, drawn per reset
    acc_sigma: float = 0.0  # m/s²


class EmulatedRobot:
    def __init__(
        self,
        backend: Backend,
        bus: FakeBus | None = None,
        calibration: reg.ServoCalibration = reg.DEFAULT_CALIBRATION,
        latency_cycles: int = 0,
        noise: SensorNoise = SensorNoise(),
        seed: int = 0,
    ) -> None:
        self.backend = backend
        self.bus = bus if bus is not None else robot_bus()
        self.calibration = calibration
        self.latency_cycles = latency_cycles
        self.noise = noise
        self.rng = np.random.default_rng(seed)
        self.ticks = 0
        self.resets = 0
        self.held = True  # physics paused until torque is enabled after a power-on
        self._pending: list[tuple[np.ndarray, np.ndarray]] = []
        self._reset_requested = False
        self.state: BodyState | None = None
        self.bus.cm730.on_write = self._cm730_written
        self._apply_reset()

    def _cm730_written(self, device: Device, address: int, data: bytes) -> None:
        power = self.bus.cm730.map.dxl_power
        if address <= power < address + len(data) and data[power - address] == 1:
            self._reset_requested = True
            for sid in SERVO_IDS:  # the servos boot: silent until the world is back at its start
                self.bus.servo(sid).powered = False

    def _apply_reset(self, state: BodyState | None = None) -> None:
        """Power-on: the world at its start pose (`state`, or a synchronous backend reset)."""
        with self.bus.lock:
            self.state = self.backend.reset() if state is None else state
            self._gyro_bias = self.rng.normal(0, self.noise.gyro_bias_sigma, 3)
            self._pending.clear()
            ticks = self.calibration.to_ticks(self.state.joint_positions)
            for sid, tick in zip(SERVO_IDS, ticks):
                servo = self.bus.servo(sid)
                servo.reset_table()  # power-on: torque off, default gains
                servo.set_u16(reg.MX_GOAL_POSITION, int(tick))
                servo.set_present(int(tick))
            self.bus.cm730.table[self.bus.cm730.map.dxl_power] = 1
            self._write_imu(self.state)
            for sid in SERVO_IDS:
                self.bus.servo(sid).powered = True
            self.held = True
            self.resets += 1

    def command(self) -> tuple[np.ndarray, np.ndarray, bool]:
        """Current targets (rad), stiffness, and whether any servo has torque."""
        goals, gains, torque = np.zeros(N_JOINTS), np.zeros(N_JOINTS), np.zeros(N_JOINTS, bool)
        for i, sid in enumerate(SERVO_IDS):
            servo = self.bus.servo(sid)
            goals[i], gains[i], torque[i] = servo.goal, servo.p_gain, servo.torque_enabled
        powered = self.bus.cm730.dxl_power
        stiffness = np.where(torque & powered, gains / reg.MX_DEFAULT_P_GAIN, 0.0)
        return self.calibration.to_radians(goals), stiffness, bool(torque.any() and powered)

    def next_request(self) -> tuple | None:
        """What the backend must do this tick: ("reset",), ("step", targets, stiffness), or None
        (the robot is held). Split from `complete` so that a server can run the physics elsewhere."""
        if self._reset_requested:
            self._reset_requested = False
            return ("reset",)
        with self.bus.lock:
            targets, stiffness, any_torque = self.command()
        if self.held and not any_torque:
            return None  # the operator holds the robot until its servos take over
        self.held = False
        self._pending.append((targets, stiffness))
        if len(self._pending) > self.latency_cycles:
            targets, stiffness = self._pending.pop(0)
        else:
            targets, stiffness = self._pending[0]
        return ("step", targets, stiffness)

    def complete(self, request: tuple, state: BodyState) -> None:
        """Take the backend's answer to `request` into the control tables."""
        if request[0] == "reset":
            self._apply_reset(state)
            return
        self.state = state
        with self.bus.lock:
            for sid, tick in zip(SERVO_IDS, self.calibration.to_ticks(state.joint_positions)):
                self.bus.servo(sid).set_present(int(tick))
            self._write_imu(state)
        self.ticks += 1

    def tick(self) -> None:
        """Advance the emulated world by one control period, synchronously."""
        request = self.next_request()
        if request is not None:
            self.complete(request, run_request(self.backend, request))

    def _write_imu(self, state: BodyState) -> None:
        gyro = state.gyro + self._gyro_bias + self.rng.normal(0, self.noise.gyro_sigma, 3)
        acc = state.specific_force + self.rng.normal(0, self.noise.acc_sigma, 3)
        cm = self.bus.cm730
        cm.set_imu(cm.map.gyro_to_counts(gyro), cm.map.acc_to_counts(acc))

    def close(self) -> None:
        self.backend.close()


def run_request(backend: Backend, request: tuple) -> BodyState:
    if request[0] == "reset":
        return backend.reset()
    return backend.step(request[1], request[2])


def build_robot(backend: str = "pybullet", gap=None, seed: int = 0,
                cm_map: reg.Cm730Map = reg.CUSTOM_CM730, separate_process: bool = False,
                realtime: bool = False) -> EmulatedRobot:
    """The fake robot's world: the PyBullet body with its reality gap (default), or the simple servo
    model for protocol tests ("simple")."""
    from simreal.workers.robot.gap import DEFAULT_GAP

    gap = DEFAULT_GAP if gap is None else gap
    bus = robot_bus(cm_map)
    if backend == "simple":
        return EmulatedRobot(SimpleServoBackend(), bus, seed=seed)
    if backend != "pybullet":
        raise ValueError(f"unknown fake-robot backend {backend!r}: use pybullet or simple")
    noise = SensorNoise(gap.gyro_noise_rad_s, gap.gyro_bias_rad_s, gap.acc_noise_m_s2)
    if separate_process:  # the pty server: physics must not hold up the serial replies
        from simreal.workers.robot.physics_process import ProcessBackend

        body = ProcessBackend(gap, seed, realtime)
    else:
        from simreal.workers.robot.pybullet_backend import PyBulletBackend

        body = PyBulletBackend(gap, seed)
    # the gap's latency is applied by the PyBullet plant's command queue
    return EmulatedRobot(body, bus, noise=noise, seed=seed)
