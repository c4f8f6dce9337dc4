"""The fused-angle feedback pipeline and the gain matrix K_a (Allgeuer & Behnke 2016; REFERENCE.md §6).

Per plane p ∈ {roll (lateral), pitch (sagittal)}, once per control cycle with gait phase φ:

    expected_p(φ) = offset_p + mag_p · sin(φ − phase_p)          (phase-dependent term optional)
    dev_p         = fused_p − expected_p
    m_p           = MeanFilter_N(dev_p)
    e_P,p         = SD(m_p, r_P)
    e_I,p         = MeanFilter_N(I_p),   I_p[n] = dev_p[n] + a·I_p[n−1],  a = 0.5^(dt / T½)
    e_D,p         = SD(slope of the weighted line of best fit over N_D samples of s_p, r_D)

where s_p = m_p (the filtered signal, default: the raw fused angle carries sensor noise that a
derivative amplifies) or s_p = dev_p. Sign: dev > 0 means the trunk leans further forward (pitch) or to
the right (roll, rotation about +x) than expected.

The PID vector is e = (e_P,roll, e_I,roll, e_D,roll, e_P,pitch, e_I,pitch, e_D,pitch) ∈ R⁶ and the
corrective actions are u = b + K_a e with K_a ∈ R^{m×6}, m = 10 action components in
`CorrectiveActions` order (arm_x, arm_y, hip_x, hip_y, support_foot_x, support_foot_y, ankle_x, ankle_y,
com_x, com_y), b the action biases.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field, fields

import numpy as np

from simreal.workers.gait.actions import CorrectiveActions
from simreal.workers.gait.filters import (ExpIntegrator, LineOfBestFitDerivative, MeanFilter,
                                          smooth_deadband)

E_NAMES: tuple[str, ...] = ("roll.p", "roll.i", "roll.d", "pitch.p", "pitch.i", "pitch.d")
E_INDEX: dict[str, int] = {name: i for i, name in enumerate(E_NAMES)}
ACTION_COMPONENTS: tuple[str, ...] = tuple(f.name for f in fields(CorrectiveActions))
ACTION_INDEX: dict[str, int] = {name: i for i, name in enumerate(ACTION_COMPONENTS)}


@dataclass(frozen=True)
class PlaneConfig:
    """Filter settings of one plane (times in control cycles unless stated)."""

    expected_offset: float = 0.0  # rad
    expected_mag: float = 0.0  # rad, amplitude of the phase-dependent term
    expected_phase: float = 0.0  # rad
    mean_n: int = 10
    deadband_p: float = 0.0  # rad
    d_n: int = 30
    deadband_d: float = 0.0  # rad/s
    d_from_filtered: bool = True
    i_half_life: float = 1.0  # s
    i_mean_n: int = 10

    def __post_init__(self) -> None:
        # a NaN here makes e NaN every cycle, and K_a e then NaN in every action (0 · NaN = NaN)
        for name in ("expected_offset", "expected_mag", "expected_phase", "deadband_p", "deadband_d"):
            v = getattr(self, name)
            if not math.isfinite(v) or (name.startswith("deadband") and v < 0):
                raise ValueError(f"{name} must be finite{' and ≥ 0' if name.startswith('deadband') else ''}, "
                                 f"got {v!r}")
        if not self.i_half_life >= 0:
            raise ValueError(f"i_half_life must be ≥ 0 s, got {self.i_half_life!r}")

    def expected(self, phase: float) -> float:
        return self.expected_offset + self.expected_mag * math.sin(phase - self.expected_phase)


@dataclass(frozen=True)
class FeedbackConfig:
    roll: PlaneConfig = field(default_factory=PlaneConfig)
    pitch: PlaneConfig = field(default_factory=PlaneConfig)


class PlaneFeedback:
    """One plane's pipeline: fused angle → (dev, e_P, e_I, e_D)."""

    def __init__(self, cfg: PlaneConfig, dt: float) -> None:
        self.cfg = cfg
        self._mean = MeanFilter(cfg.mean_n)
        self._slope = LineOfBestFitDerivative(cfg.d_n, dt)
        self._integ = ExpIntegrator(cfg.i_half_life, dt)
        self._i_mean = MeanFilter(cfg.i_mean_n)

    def reset(self) -> None:
        for f in (self._mean, self._slope, self._integ, self._i_mean):
            f.reset()

    def update(self, fused: float, phase: float) -> tuple[float, float, float, float]:
        dev = fused - self.cfg.expected(phase)
        m = self._mean.update(dev)
        e_p = smooth_deadband(m, self.cfg.deadband_p)
        e_i = self._i_mean.update(self._integ.update(dev))
        e_d = smooth_deadband(self._slope.update(m if self.cfg.d_from_filtered else dev), self.cfg.deadband_d)
        return dev, e_p, e_i, e_d


@dataclass(frozen=True)
class FeedbackOutput:
    e: np.ndarray  # the PID vector, E_NAMES order, shape (6,)
    dev_roll: float
    dev_pitch: float


class FeedbackPipeline:
    """Both planes; `update(pitch, roll, phase)` once per cycle."""

    def __init__(self, cfg: FeedbackConfig, dt: float) -> None:
        self.cfg = cfg
        self.roll = PlaneFeedback(cfg.roll, dt)
        self.pitch = PlaneFeedback(cfg.pitch, dt)

    def reset(self) -> None:
        self.roll.reset()
        self.pitch.reset()

    def update(self, fused_pitch: float, fused_roll: float, phase: float) -> FeedbackOutput:
        dr, pr, ir, drr = self.roll.update(fused_roll, phase)
        dp, pp, ip, dpp = self.pitch.update(fused_pitch, phase)
        return FeedbackOutput(np.array([pr, ir, drr, pp, ip, dpp]), dr, dp)


class GainMatrix:
    """u = b + K_a e, K_a ∈ R^{10×6}, b ∈ R^{10}.

    Build it from named entries: `GainMatrix({("ankle_y", "pitch.p"): 0.4}, bias={"com_x": 0.002})`.
    Unknown action components or PID-term names raise ValueError naming the valid ones.
    """

    def __init__(self, gains: dict[tuple[str, str], float] | None = None,
                 bias: dict[str, float] | None = None) -> None:
        self.K = np.zeros((len(ACTION_COMPONENTS), len(E_NAMES)))
        self.b = np.zeros(len(ACTION_COMPONENTS))
        for (action, term), g in (gains or {}).items():
            self.K[self._action(action), self._term(term)] += float(g)
        for action, v in (bias or {}).items():
            self.b[self._action(action)] = float(v)
        if not (np.all(np.isfinite(self.K)) and np.all(np.isfinite(self.b))):
            raise ValueError("gains and biases must be finite (a NaN or inf gain makes every action NaN)")

    @staticmethod
    def _action(name: str) -> int:
        if name not in ACTION_INDEX:
            raise ValueError(f"unknown corrective action {name!r}; valid: {', '.join(ACTION_COMPONENTS)}")
        return ACTION_INDEX[name]

    @staticmethod
    def _term(name: str) -> int:
        if name not in E_INDEX:
            raise ValueError(f"unknown PID term {name!r}; valid: {', '.join(E_NAMES)}")
        return E_INDEX[name]

    def activations(self, e: np.ndarray) -> np.ndarray:
        """u = b + K_a e; rows that overflow are evaluated as ±inf with the sign of the exact sum."""
        e = np.asarray(e, dtype=float)
        with np.errstate(over="ignore", invalid="ignore"):  # an overflow is handled below, not a warning
            u = self.b + self.K @ e
        if not np.all(np.isfinite(u)) and np.all(np.isfinite(e)):
            # gains far beyond the bounds: two overflowing terms of opposite sign give inf − inf = NaN where
            # the exact u_j is a huge finite number; u_j = c·(b_j/c + Σ_k (K_jk/c) e_k), c = max |K_j|, |b_j|,
            # rounds it to ±inf with the right sign, which the action limits then clip like any large u_j
            for j in np.flatnonzero(~np.isfinite(u)):
                c = max(float(np.max(np.abs(self.K[j]))), abs(float(self.b[j])))
                with np.errstate(over="ignore"):
                    u[j] = c * (self.b[j] / c + (self.K[j] / c) @ e)
        return u

    def actions(self, e: np.ndarray) -> CorrectiveActions:
        return CorrectiveActions.from_array(self.activations(e))
