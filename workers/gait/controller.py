"""`GaitController`: one control cycle of the fused-angle feedback gait (read → update → write).

    state ──> fused angles (θ pitch, φ roll) ──> fall check
          └─> feedback pipeline (dev, e ∈ R⁶) ──> u = b + K_a e ──> open-loop gait(v(t), u) ──> targets

The walking sequence gives the velocity command v(t); the gait phase φ feeds the phase-dependent
expected angle. The controller accumulates the stability integral S = Σ|e_P,i|·dt of the scenario's
plane and keeps a trace of what the paper plots (phase plots of the fused pitch and roll deviations).
It knows nothing about the plant (pypot's controller: update() is one read-then-write cycle).

It never returns a non-finite joint target: a NaN or inf in what it reads (time, orientation, trunk
height) or in what it computes raises (ValueError, FloatingPointError); `run_walk` then stops the plant
safely and the trial fails instead of recording a cost. Gyro and joint positions are not read here.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from simreal.workers.gait.actions import CorrectiveActions
from simreal.workers.gait.cost import StabilityIntegral
from simreal.workers.gait.feedback import E_INDEX, FeedbackPipeline
from simreal.workers.gait.fused import fused_angles
from simreal.workers.gait.open_loop import OpenLoopGait
from simreal.workers.gait.plant import CONTROL_DT, JointCommand, SensorState
from simreal.workers.gait.scenarios import Scenario

TRACE_FIELDS = ("t", "phase", "pitch", "roll", "dev_pitch", "dev_roll", "e_p_pitch", "e_p_roll", "v_x")


@dataclass
class Trace:
    """Per-cycle record for phase plots: time s, gait phase rad, fused pitch/roll rad, their deviations
    from the expected angles rad, e_P of both planes rad, walked forward speed m/s."""

    rows: list[tuple[float, ...]] = field(default_factory=list)

    def append(self, *values: float) -> None:
        self.rows.append(tuple(float(v) for v in values))

    def as_arrays(self) -> dict[str, np.ndarray]:
        data = np.array(self.rows, dtype=float).reshape(-1, len(TRACE_FIELDS))
        return {name: data[:, i] for i, name in enumerate(TRACE_FIELDS)}


class GaitController:
    """The gait of one walk for a scenario and a parameter set x."""

    def __init__(self, scenario: Scenario, params: dict[str, float], dt: float = CONTROL_DT,
                 trace: bool = True) -> None:
        if not (math.isfinite(dt) and dt > 0):
            raise ValueError(f"control period dt must be a finite number of seconds > 0, got {dt!r}")
        self.scenario = scenario
        self.dt = dt
        self.gains = scenario.gain_matrix(params)
        self.feedback = FeedbackPipeline(scenario.feedback, dt)
        self.gait = OpenLoopGait(scenario.gait_config())
        self.sequence = scenario.sequence
        self.stability = StabilityIntegral(dt)
        self.trace = Trace() if trace else None
        self.fall_reason: str | None = None
        self.t0: float | None = None
        self.t = 0.0
        self._e_p = E_INDEX[f"{scenario.plane}.p"]

    def initial_positions(self) -> np.ndarray:
        """Joint targets of the gait's halt pose, where the walk starts."""
        return self.gait.halt_positions()

    @property
    def fell(self) -> bool:
        return self.fall_reason is not None

    def done(self) -> bool:
        return self.fell or self.sequence.is_done(self.t)

    def update(self, state: SensorState) -> JointCommand:
        if not math.isfinite(state.t):  # a NaN time never reaches the sequence's end: the walk would not stop
            raise ValueError(f"sensor time is not finite: {state.t!r}")
        if state.trunk_height is not None and not math.isfinite(state.trunk_height):
            raise ValueError(f"trunk height is not finite: {state.trunk_height!r}")  # NaN would pass the check
        if self.t0 is None:
            self.t0 = state.t
        self.t = state.t - self.t0
        f = fused_angles(state.orientation)  # raises on a non-finite orientation
        reason = self.scenario.fall.fell(f.pitch, f.roll, f.hemisphere, state.trunk_height)
        if reason is not None and self.fall_reason is None:
            self.fall_reason = f"t={self.t:.2f} s: {reason}"
        phase = self.gait.phase
        fb = self.feedback.update(f.pitch, f.roll, phase)
        self.stability.add(fb.e[self._e_p])
        u = self.scenario.limit_actions(self.gains.activations(fb.e))
        targets = self.gait.step(self.dt, self.sequence.command(self.t), CorrectiveActions.from_array(u))
        if not np.all(np.isfinite(targets)):  # last line of defence: never a NaN command to a servo
            bad = [i for i, v in enumerate(targets) if not math.isfinite(v)]
            raise FloatingPointError(f"t={self.t:.2f} s: non-finite joint targets at indices {bad} "
                                     f"(e = {fb.e.tolist()}, u = {np.asarray(u).tolist()})")
        if self.trace is not None:
            self.trace.append(self.t, phase, f.pitch, f.roll, fb.dev_pitch, fb.dev_roll,
                              fb.e[E_INDEX["pitch.p"]], fb.e[E_INDEX["roll.p"]], self.gait.velocity[0])
        return JointCommand(targets)
