"""The 100 Hz cycle's timing record (`SerialPlant.stats`, `timing_fields`): a stalled controller shows up
as late cycles in the trial, and the plant does not try to catch up with a burst of cycles.

The emulated robot and the real driver over the in-process loopback, on simulated time: the stall is an
exact 35 ms jump of the clock (the body goes on moving, as it would while the robot PC's loop is starved)."""
from __future__ import annotations

from simreal.workers.gait.open_loop import OpenLoopGait
from simreal.workers.gait.plant import CONTROL_DT
from simreal.workers.gait.scenarios import get_scenario
from simreal.workers.gait.walk import run_walk
from simreal.workers.robot.direct import EmulatedClock, LoopbackTransport
from simreal.workers.robot.driver import Cm730Driver
from simreal.workers.robot.emulated import build_robot
from simreal.workers.robot.real_trial import timing_fields
from simreal.workers.robot.serial_plant import SerialPlant

SHORT = get_scenario("ankle2d").with_sequence(on_spot_s=0.5, forward_s=0.5)
EXPERT = {"ankle_tilt.p": 0.1, "ankle_tilt.d": 0.05}


class StallingClock(EmulatedClock):
    """Simulated time that jumps by `stall` seconds (ticking the body through it) at the n-th `now()`
    after `arm()`, as if the controller's thread had been descheduled."""

    def __init__(self, robot, stalls: dict[int, float]) -> None:
        super().__init__(robot)
        self.stalls, self.calls, self.armed = stalls, 0, False

    def now(self) -> float:
        if self.armed:
            self.calls += 1
            if self.calls in self.stalls:
                self.sleep_until(self.t + self.stalls[self.calls])
        return self.t


def _walk(stalls: dict[int, float]) -> tuple[SerialPlant, int]:
    robot = build_robot("pybullet", None, 3)
    try:
        clock = StallingClock(robot, stalls)
        plant = SerialPlant(Cm730Driver(LoopbackTransport(robot), timeout=0.001), clock=clock,
                            start_pose=OpenLoopGait(SHORT.gait_config()).halt_positions())
        original = plant.read

        def read():  # arm the stalls once the walk's own cycles begin (after the ramp and the settling)
            clock.armed = True
            return original()

        plant.read = read
        result = run_walk(plant, SHORT, EXPERT, seed=3, trace=False)
        assert not result.fell
        return plant, round(result.sim_seconds / CONTROL_DT)
    finally:
        robot.close()


def test_a_stall_of_the_loop_is_counted_as_late_cycles_in_the_trials_timing():
    calm, walk_cycles = _walk({})
    calm_timing = timing_fields(calm)
    assert calm_timing["late_cycles"] == 0 and calm_timing["missing_imu"] == 0, calm_timing
    assert calm_timing["cycles"] >= walk_cycles >= 95, calm_timing

    stalled, _ = _walk({20: 0.035, 61: 0.012, 80: 0.025})  # 3.5 and 2.5 periods late; 1.2 is within one
    timing = timing_fields(stalled)
    assert timing["late_cycles"] == 2, timing
    # no burst to catch up: the stalled walk has ≈ the 35 + 25 ms fewer cycles, not the same number
    assert calm_timing["cycles"] - 7 <= timing["cycles"] <= calm_timing["cycles"] - 4, (calm_timing, timing)
    assert timing["link_timeouts"] == 0 and timing["link_retries"] == 0, timing
