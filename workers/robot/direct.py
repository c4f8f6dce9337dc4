"""Direct evaluation of the emulated robot: the same robot, gap, bus, driver and serial plant as a real
trial against `simreal fake-robot`, without the pseudo-terminal and without waiting for the wall clock.

The driver talks to a `LoopbackTransport` that hands every packet to the fake bus in-process, and the
plant's clock is an `EmulatedClock` that steps the emulated robot one tick per control period instead of
sleeping. So the whole path — IMU registers, attitude filter, tick quantization, P gains, latency — is
the real trial's, only faster than real time: the ground truth for benchmarks.
"""
from __future__ import annotations

from simreal.workers.gait.plant import CONTROL_DT
from simreal.workers.robot.driver import Cm730Driver
from simreal.workers.robot.emulated import EmulatedRobot, build_robot
from simreal.workers.robot.gap import RealityGap


class LoopbackTransport:
    """pyserial's surface (write/read/in_waiting/reset_input_buffer/close) onto a `FakeBus`."""

    def __init__(self, robot: EmulatedRobot) -> None:
        self.robot = robot
        self._rx = bytearray()
        self.closed = False

    def write(self, data: bytes) -> int:
        for _, reply in self.robot.bus.handle(bytes(data)):
            self._rx += reply
        return len(data)

    @property
    def in_waiting(self) -> int:
        return len(self._rx)

    def read(self, size: int = 1) -> bytes:
        out = bytes(self._rx[:size])
        del self._rx[:size]
        return out

    def reset_input_buffer(self) -> None:
        self._rx.clear()

    def close(self) -> None:
        self.closed = True


class EmulatedClock:
    """Simulated time: `sleep_until(t)` ticks the emulated robot until its time reaches t."""

    def __init__(self, robot: EmulatedRobot) -> None:
        self.robot = robot
        self.t = 0.0

    def now(self) -> float:
        return self.t

    def sleep_until(self, t: float) -> None:
        while self.t < t - 1e-9:
            self.robot.tick()
            self.t = round(self.t + CONTROL_DT, 9)


RESTAND_SEED_STEP = 1_000_003  # a fresh stand-up draw per retry, far from the seeds of other walks


def evaluate_direct(scenario, params: dict[str, float], seed: int = 0, gap: RealityGap | None = None,
                    safe_state: str = "crouch", trace: bool = False, restand: int = 0) -> dict:
    """One real-fidelity walk on the emulated robot, faster than real time (see `_evaluate_once`).

    restand: how often to stand the robot up again, with a fresh perturbation (seed + k·1 000 003), when
    it did not stand upright (`NotUpright`) — what an operator does; the result says how often
    ("restands"). With 0 the fault is raised, as in a real trial."""
    from simreal.workers.robot.serial_plant import NotUpright

    k = 0
    while True:
        try:
            out = _evaluate_once(scenario, params, seed + k * RESTAND_SEED_STEP, gap, safe_state, trace)
        except NotUpright:
            if k == restand:
                raise
            k += 1
            continue
        out["restands"] = k
        return out


def _evaluate_once(scenario, params: dict[str, float], seed: int, gap: RealityGap | None,
                   safe_state: str, trace: bool) -> dict:
    """One real-fidelity walk on the emulated robot, faster than real time.

    Returns the fields of a sim trial: cost, costs, fell, stability, penalty, distance_m (from the
    emulation's ground truth), sim_seconds, wall_seconds (and fall_reason); with trace=True also
    "trace": the controller's per-cycle trace as lists (for phase plots), plus "true_pitch" and
    "true_roll": the emulated body's true fused angles at each cycle (the controller sees the attitude
    filter's estimate).
    """
    from simreal.workers.gait.open_loop import OpenLoopGait
    from simreal.workers.gait.scenarios import get_scenario
    from simreal.workers.gait.walk import run_walk
    from simreal.workers.robot.serial_plant import SerialPlant

    scenario = get_scenario(scenario) if isinstance(scenario, str) else scenario
    params = scenario.validate(params)
    robot = build_robot("pybullet", gap, seed)
    try:
        driver = Cm730Driver(LoopbackTransport(robot), timeout=0.001)
        plant = SerialPlant(driver, safe_state=safe_state, clock=EmulatedClock(robot),
                            start_pose=OpenLoopGait(scenario.gait_config()).halt_positions())
        start = robot.state.extra.get("base_position")
        truth = _TruthRecorder(robot) if trace else None
        result = run_walk(plant, scenario, params, seed=seed, trace=trace, should_stop=truth)
        if truth is not None and len(truth.pitch) < len(result.trace.get("t", ())):
            truth()  # the walk's last cycle is traced but not polled (after a fall: the crouched body)
        end = robot.state.extra.get("base_position")
    finally:
        robot.close()
    out = trial_fields(result)
    out["distance_m"] = None if start is None or end is None else float(end[0] - start[0])
    if trace:
        out["trace"] = {k: v.tolist() for k, v in result.trace.items()}
        out["trace"].update(truth.as_lists())  # the emulation's true fused angles beside the estimate
    return out


class _TruthRecorder:
    """Polled by `run_walk` once per cycle (as `should_stop`): records the body's true fused pitch and
    roll, which the robot itself can only estimate. Never asks the walk to stop."""

    def __init__(self, robot: EmulatedRobot) -> None:
        self.robot = robot
        self.pitch: list[float] = []
        self.roll: list[float] = []

    def __call__(self) -> bool:
        from simreal.workers.gait.fused import fused_angles

        f = fused_angles(self.robot.state.orientation)
        self.pitch.append(float(f.pitch))
        self.roll.append(float(f.roll))
        return False

    def as_lists(self) -> dict[str, list[float]]:
        return {"true_pitch": self.pitch, "true_roll": self.roll}


def trial_fields(result) -> dict:
    """A `WalkResult` as the JSON-ready fields of a trial (plain floats)."""
    s = result.summary()
    out = {k: (float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else v) for k, v in s.items()}
    out["fell"] = bool(result.fell)
    out["costs"] = [float(result.cost)]
    return out
