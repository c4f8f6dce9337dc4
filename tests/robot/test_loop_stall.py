"""A stall of the 100 Hz loop itself (a starved process, Ctrl-Z then `fg`) longer than the IMU watchdog's
100 ms: the walk went that long without an IMU packet and without a fall check, and the attitude filter,
which integrates one period per reading, missed whatever the trunk did meanwhile. It is a watchdog fault,
as a silent IMU is, not a walk that goes on (before: the next reading reset the watchdog; a 1.5 s SIGSTOP
mid-walk gave a done trial with its cost). The real fake robot on a real pty; the stall is a real pause."""
from __future__ import annotations

import time

import numpy as np
import pytest

from simreal.workers.gait.joints import N_JOINTS
from simreal.workers.gait.plant import JointCommand
from simreal.workers.robot.driver import Cm730Driver
from simreal.workers.robot.serial_plant import PlantFault, RealTimeClock, SerialPlant


class _PausingClock(RealTimeClock):
    """The real clock; its `sleep_until` pauses `pause` s more once, when armed (the thread is not run)."""

    def __init__(self, pause: float) -> None:
        self.pause = pause
        self.armed = False

    def sleep_until(self, t: float) -> None:
        super().sleep_until(t)
        if self.armed:
            self.armed = False
            time.sleep(self.pause)


def test_a_stall_of_the_loop_longer_than_the_imu_watchdog_is_a_fault(fake_robot_factory):
    fake = fake_robot_factory("--backend", "simple")
    clock = _PausingClock(pause=0.4)
    plant = SerialPlant(Cm730Driver.open(str(fake.link)), safe_state="torque-off", clock=clock,
                        start_pose=np.zeros(N_JOINTS), ramp_s=0.05, settle_s=0.05)
    try:
        plant.reset()
        for _ in range(10):
            plant.write(JointCommand(np.zeros(N_JOINTS)))
            plant.read()
        clock.armed = True
        with pytest.raises(PlantFault, match=r"no valid IMU packet from the CM730 for [0-9]+ ms \(the 100 Hz loop"):
            for _ in range(20):
                plant.write(JointCommand(np.zeros(N_JOINTS)))
                plant.read()
        assert plant.stopped and plant.safe_state_reached
    finally:
        plant.close()
