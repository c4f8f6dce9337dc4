"""The plant interface: what the gait controller reads sensors from and writes joint targets to.

One control cycle (100 Hz, `CONTROL_DT`) is read → update → write, as in ros2_control's hardware
interface. The controller never knows whether the plant is PyBullet (`simreal.workers.sim`) or the
robot's CM730 over a serial port (`simreal.workers.robot`):

    state = plant.read()               # blocks until the cycle's sensor data are in
    command = controller.update(state)
    plant.write(command)               # PyBullet: steps the physics one control period

Orientation arrives already estimated (`SensorState.orientation`): the PyBullet plant takes it from the
simulator (with modelled sensor noise), the serial plant from its attitude filter over the IMU.
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Protocol

import numpy as np

from simreal.workers.gait.joints import N_JOINTS

CONTROL_DT = 0.01  # s; the robot's gait runs at 100 Hz


@dataclass(frozen=True)
class SensorState:
    """One cycle's sensor data.

    t: plant time in s since the plant was reset (simulated time or monotonic wall time).
    orientation: trunk orientation as a unit quaternion (w, x, y, z), body → world.
    gyro: trunk angular velocity in the body frame, rad/s, shape (3,).
    joint_positions: measured joint angles, rad, shape (N_JOINTS,) in `joints.JOINTS` order.
    trunk_height: height of the trunk origin above the ground in m, where the plant can know it
        (simulators); None on the real robot.
    """

    t: float
    orientation: np.ndarray
    gyro: np.ndarray
    joint_positions: np.ndarray
    trunk_height: float | None = None
    extra: dict = field(default_factory=dict)  # plant-specific diagnostics (e.g. position in the world)


@dataclass(frozen=True)
class JointCommand:
    """One cycle's command.

    positions: joint targets, rad, shape (N_JOINTS,) in `joints.JOINTS` order.
    stiffness: per-joint stiffness in [0, 1] (1 = the servo's nominal P gain, 0 = limp), shape (N_JOINTS,).
    """

    positions: np.ndarray
    stiffness: np.ndarray = field(default_factory=lambda: np.ones(N_JOINTS))


class Plant(Protocol):
    """A robot the controller can run on, one `CONTROL_DT` cycle at a time."""

    def reset(self) -> SensorState:
        """Bring the plant to its start state and return the first sensor reading."""

    def read(self) -> SensorState:
        """Return the current cycle's sensor data."""

    def write(self, command: JointCommand) -> None:
        """Send the cycle's joint targets (and, in simulation, advance time by CONTROL_DT)."""

    def safe_stop(self) -> None:
        """Bring the robot to its safe state (crouch or torque off); must not raise."""

    def close(self) -> None:
        """Release the plant's resources."""
