"""One real trial: the safety rules around a walk on the robot (or the fake robot) over its serial port.

Order of events, each rule before anything moves:
1. the parameters are checked against the bounds (the study's, or the scenario's): out of bounds →
   `ParamsRefused`, the port is never opened;
2. the operator confirms that the robot stands ready (unless confirm=False);
3. the port is opened, the plant powers the servos, ramps to the start pose, and the walk runs in real
   time; a fall stops the gait and brings the robot to its safe state (the walk calls `safe_stop`);
4. a watchdog fault → `PlantFault` (the robot is in its safe state, the reason says why); an interrupt
   (SIGINT/SIGTERM, a cancel) → `PlantInterrupted`: never a result.
"""
from __future__ import annotations

import builtins
import math
import signal
import sys
import threading
from collections.abc import Callable

from simreal.workers.robot import registers as reg
from simreal.workers.robot.serial_plant import PlantFault, PlantInterrupted, SerialPlant

__all__ = ["run_real_trial", "walk_real", "check_bounds", "timing_fields", "ask_operator", "describe_walk",
           "ParamsRefused", "PlantFault", "PlantInterrupted"]


class ParamsRefused(ValueError):
    """Parameters outside the allowed bounds: refused before the robot moves."""


def check_bounds(params: dict[str, float], bounds: dict[str, tuple[float, float]],
                 what: str = "its bounds") -> dict[str, float]:
    """Every bounded parameter present, finite and inside [lo, hi]; no unknown parameters. `what` names
    the bounds in the refusal (the study's, or this robot's limits: limits.py)."""
    unknown = sorted(set(params) - set(bounds))
    if unknown:
        raise ParamsRefused(f"unknown parameter(s) {', '.join(unknown)}; bounded are {', '.join(bounds)}")
    out = {}
    for name, (lo, hi) in bounds.items():
        if name not in params:
            raise ParamsRefused(f"parameter {name} missing")
        try:
            value = float(params[name])
        except (TypeError, ValueError):
            raise ParamsRefused(f"parameter {name} = {params[name]!r} is not a number") from None
        if not math.isfinite(value) or not lo <= value <= hi:
            raise ParamsRefused(f"parameter {name} = {value} outside {what} [{lo}, {hi}]: refused "
                                "before anything moves")
        out[name] = value
    return out


def ask_operator(prompt: str, input_fn: Callable[[str], str] = input) -> str:
    """`input_fn(prompt)`, with the prompt's line ended where no terminal echoed the operator's Enter (stdin
    or stdout not a terminal) or where input ended (EOF: Ctrl-D is not echoed either): what came next, an
    error or the next prompt, ran on after the prompt on the same line."""
    try:
        answer = input_fn(prompt)
    except EOFError:
        _end_line(input_fn)
        raise
    if not (_isatty(sys.stdin) and _isatty(sys.stdout)):
        _end_line(input_fn)
    return answer


def describe_walk(sequence) -> str:
    """A WalkSequence in the operator's words: "a walk of 2 s: 1 s on the spot, then 1 s forward at 0.1 m/s"."""
    return (f"a walk of {sequence.duration:g} s: {sequence.on_spot_s:g} s on the spot, then {sequence.forward_s:g} s "
            f"forward at {sequence.forward_speed:g} m/s")


def _end_line(input_fn: Callable[[str], str]) -> None:
    if input_fn is builtins.input:  # the prompt went to stdout; a caller's own input_fn wrote nothing
        print(flush=True)


def _isatty(stream) -> bool:
    try:
        return stream is not None and stream.isatty()
    except ValueError:  # closed
        return False


def walk_real(scenario, params: dict[str, float], port: str, baud: int = 1_000_000, seed: int = 0,
              safe_state: str = "crouch", interrupt: threading.Event | None = None,
              progress: Callable[[float], None] | None = None, cm_map: reg.Cm730Map = reg.CUSTOM_CM730,
              bounds: dict[str, tuple[float, float]] | None = None, realtime: bool = True) -> dict:
    """Check bounds, open the port, walk once in real time; return the trial's fields.

    realtime: run the walk's thread at SCHED_FIFO where permitted (`simreal.workers.robot.realtime`)."""
    from simreal.workers.gait.open_loop import OpenLoopGait
    from simreal.workers.gait.walk import run_walk
    from simreal.workers.robot.direct import trial_fields
    from simreal.workers.robot.driver import Cm730Driver, LinkError
    from simreal.workers.robot.realtime import realtime as realtime_section

    params = check_bounds(scenario.validate(params), bounds if bounds is not None else scenario.bounds)
    interrupt = interrupt or threading.Event()
    try:
        driver = Cm730Driver.open(port, baud, cm_map=cm_map)
    except LinkError as exc:
        raise PlantFault(str(exc)) from exc
    plant = SerialPlant(driver, safe_state=safe_state, interrupt=interrupt,
                        start_pose=OpenLoopGait(scenario.gait_config()).halt_positions())
    try:
        with realtime_section(realtime):
            result = run_walk(plant, scenario, params, seed=seed, trace=False, progress=progress,
                              should_stop=interrupt.is_set)
            if result.fall_reason == "stopped":
                plant.safe_stop()  # the crouch keeps the walk's priority: its 100 Hz matters as much
        if result.fall_reason == "stopped":
            raise PlantInterrupted(f"{plant.interrupt_reason} at t = {result.sim_seconds:.2f} s; "
                                   f"{plant.safe_state_note()}")
    finally:
        plant.close()
    out = trial_fields(result)
    out["safe_state_reached"] = plant.safe_state_reached if result.fell else None
    out["timing"] = timing_fields(plant)
    return out


def timing_fields(plant: SerialPlant) -> dict[str, int]:
    """How well the walk kept its 100 Hz: a walk whose cycles ran late, or whose IMU packets were lost,
    was not the controller the parameters describe (the cost measures the machine's load as well). Kept
    with every real trial so that a suspect cost can be told from a bad controller afterwards."""
    d = plant.driver.stats
    return {"cycles": plant.stats.cycles, "late_cycles": plant.stats.late_cycles,
            "missing_imu": plant.stats.missing_imu, "link_retries": d.retries, "link_timeouts": d.timeouts,
            "link_stale_replies": d.stale_replies}


def run_real_trial(scenario, params: dict[str, float], port: str, baud: int = 1_000_000,
                   confirm: bool = True, seed: int = 0, safe_state: str = "crouch",
                   input_fn: Callable[[str], str] = input) -> dict:
    """`simreal trial --fidelity real`: one trial with the operator at the keyboard.

    Returns cost, costs, fell, stability, penalty, distance_m (None: the robot does not know it),
    sim_seconds, wall_seconds (and fall_reason, raw_stability). Raises ParamsRefused, PlantFault
    (watchdog, link) or PlantInterrupted (Ctrl-C / SIGTERM: safe stop, no result).
    """
    from simreal.workers.gait.scenarios import get_scenario

    scenario = get_scenario(scenario) if isinstance(scenario, str) else scenario
    params = check_bounds(scenario.validate(params), scenario.bounds)
    if confirm:
        ask_operator(f"Real trial of {scenario.name} with {params} ({describe_walk(scenario.sequence)}): "
                     "stand the robot up, then press Enter ", input_fn)
    interrupt = threading.Event()
    installed = _install_interrupt(interrupt)
    try:
        return walk_real(scenario, params, port, baud, seed, safe_state, interrupt)
    finally:
        _restore(installed)


def _install_interrupt(interrupt: threading.Event) -> dict:
    """SIGINT/SIGTERM set `interrupt` (the plant stops safely); a second one raises KeyboardInterrupt."""
    if threading.current_thread() is not threading.main_thread():
        return {}

    def handler(signum, frame):  # noqa: ARG001
        if interrupt.is_set():
            raise KeyboardInterrupt
        interrupt.set()

    old = {}
    for sig in (signal.SIGINT, signal.SIGTERM):
        old[sig] = signal.signal(sig, handler)
    return old


def _restore(old: dict) -> None:
    for sig, handler in old.items():
        signal.signal(sig, handler)
