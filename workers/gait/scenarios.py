"""Study scenarios: which gains are learned, their bounds, and everything else held fixed.

A scenario maps a parameter vector x ∈ [0, x_max] onto the gain matrix K_a (`GainMatrix`): each
parameter adds its value, times a fixed sign, to one entry (action component, PID term). Everything
else — the fixed lateral gains that keep the robot from falling sideways while sagittal gains are
studied, the expected angles and deadbands, the walking sequence, the fall thresholds and fall cost,
the penalty ν — is fixed per scenario, so that a sim trial and a real trial differ only in the plant.

Scenarios (the paper's two, "Scenarios"):
- `ankle2d`:  x = (ankle_tilt.p, ankle_tilt.d) → ankle_y ← K_P e_P,pitch + K_D e_D,pitch
- `arm_ankle4d`: x = (arm_swing.p, arm_swing.d, ankle_tilt.p, ankle_tilt.d) → additionally
  arm_y ← K_P e_P,pitch + K_D e_D,pitch
Both study the sagittal plane: J = ∫|e_P,pitch| dt + ν(x).

How the studies were made meaningful (REFERENCE.md §8's known difficulty; figures measured with
`python -m simreal.workers.sim.landscape`, full 10 s walks at the gait's default 0.3 m/s, 3 repeats,
seed 1):
- A systematic error to correct: the open-loop walk leans forward (mean fused pitch ≈ 0.03 rad while
  walking forward) while the expected pitch is upright (0), so zero gains walk but accumulate S ≈ 31;
  a constant 0.04 rad of ankle tilt alone straightens the walk, so a gain that holds it there without
  oscillating wins.
- D from the filtered signal: the slope of an 8-sample (80 ms) line of best fit over the mean-filtered
  deviation. A 20-sample window lagged the ≈ 1.2 Hz trunk oscillation so much that every D made
  things worse; with 8 samples D damps what P excites: P alone oscillates (P 0.5 → 53) or falls
  (P 0.75 → 2/3, P 1.5 → 3/3), P 0.75 with D 0.2 is the grid's best (17.3, 44% below zero gains).
  Re-measured on 13 Dec 2026 (the experiment's 7 × 7 sim grid, 3 walks per point): zero gains 30.6,
  best (0.75, 0.2) 17.9, 42 % below.
- Ankle tilt limited to ±0.08 rad: beyond ≈ 0.1 rad toe-down the heel lifts and more tilt tips the
  robot forward (a runaway, not an oscillation; standing with 0.25 rad of tilt topples it); the limit
  keeps large P gains dangerous but lets D-damped gains work.
- The lateral plane is held by a fixed hip-roll P gain of 0.3 (roll std 0.042 → 0.037 rad, fewer
  lateral falls at large sagittal gains); it is not studied.
- Deadband r_P = 0.01 rad: the 0.004 rad sensor noise and its 0.003 rad bias stay inside it.
- Bounds x_max = (1.5, 0.3): the penalty ν (λ = 0.75) starts to bite above P ≈ 1 and makes the
  low-S corner (P 1.5, D 0.2: S 14.7, J 21.5) worse than the interior optimum.
- arm_ankle4d: the arms are light (2 × 0.49 kg of 6.5 kg) and have little authority over the pitch.
  Arms back on a forward lean (P, shifting the CoM back) does not straighten the trunk: at the ankle
  optimum (0.75, 0.1) arm P 1 → 17.2 as without arms (17.25), P 4 → 19.2, P 6 falls 1/3; alone, P 5
  doubles the cost (63). Arms forward on a forward pitch *rate* (D, sign −1: their reaction torque at
  the shoulders pitches the trunk back) damps a little: arm D 0.3 → 16.5 (−4 %), 1.2 → 18.6, 1.5 → 20.3,
  2.0 falls 2/3; without ankle gains arm D 0.6 falls 1/3, 1.5 falls 3/3. Bounds (6, 1.5) and an arm
  limit of ±1.2 rad therefore put the falls inside the box on the arm axes too; the interior optimum is
  the ankle's, with a small arm D. (With the first bounds (3, 0.6) and ±0.4 rad the arms did nothing.)
  On the experiment's 4⁴ grids (2 walks per point, 13 Dec 2026): at ankle (0.5, 0.1) arm D 1.0 costs
  18.9 against 20.3 without in the sim, and 19.3 against 25.3 on the emulated robot (−24 %: with its
  30 ms of latency the arms' damping matters more); arm P 6 falls in both; 90 of 256 sim points and 142
  of 256 robot points have falls. Zero gains: 28.6 sim, 33.7 robot.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from simreal.workers.gait.cost import PAPER_PENALTY, FallCost, FallThresholds, Penalty
from simreal.workers.gait.feedback import ACTION_INDEX, FeedbackConfig, GainMatrix, PlaneConfig
from simreal.workers.gait.open_loop import GaitConfig
from simreal.workers.gait.sequence import WalkSequence


@dataclass(frozen=True)
class Parameter:
    """One studied gain: x_i ∈ [0, upper] enters K_a[action, term] with `sign`."""

    name: str
    upper: float
    action: str  # CorrectiveActions component, e.g. "ankle_y"
    term: str  # PID term, e.g. "pitch.p"
    sign: float = 1.0
    doc: str = ""


@dataclass(frozen=True)
class Scenario:
    name: str
    description: str
    parameters: tuple[Parameter, ...]
    plane: str  # "pitch" (sagittal) or "roll" (lateral): the plane of the stability integral
    expert: dict[str, float]
    expert_doc: str
    fixed_gains: dict[tuple[str, str], float] = field(default_factory=dict)
    bias: dict[str, float] = field(default_factory=dict)
    # |u_j| ≤ limit_j per action component (as the robot's feedback gait limits each action): a foot
    # tilted toe-down beyond ≈ 0.1 rad lifts the heel, and more tilt then tips the robot forward instead
    # of holding it back (measured: constant ankle_y 0.04 rad straightens the walk, 0.25 rad topples it).
    action_limits: dict[str, float] = field(default_factory=dict)
    feedback: FeedbackConfig = field(default_factory=FeedbackConfig)
    gait: dict[str, float] = field(default_factory=dict)  # GaitConfig overrides
    sequence: WalkSequence = field(default_factory=WalkSequence)
    fall: FallThresholds = field(default_factory=FallThresholds)
    fall_cost: FallCost = field(default_factory=FallCost)
    penalty: Penalty = PAPER_PENALTY

    def __post_init__(self) -> None:
        if self.plane not in ("pitch", "roll"):
            raise ValueError(f"scenario {self.name!r}: plane must be 'pitch' or 'roll', got {self.plane!r}")
        for par in self.parameters:  # a NaN or non-positive bound makes ν(x), and so every cost, NaN or meaningless
            if not (np.isfinite(par.upper) and par.upper > 0 and np.isfinite(par.sign)):
                raise ValueError(f"scenario {self.name!r}: parameter {par.name!r} needs a finite upper bound > 0 "
                                 f"and a finite sign, got upper={par.upper!r}, sign={par.sign!r}")
        for name, limit in self.action_limits.items():
            if name not in ACTION_INDEX or not limit > 0:
                raise ValueError(f"scenario {self.name!r}: bad action limit {name}={limit}")
        GainMatrix(dict(self.fixed_gains), dict(self.bias))  # unknown action or term names raise here
        GainMatrix({(p.action, p.term): 0.0 for p in self.parameters})
        if set(self.expert) != set(self.names):
            raise ValueError(f"scenario {self.name!r}: expert gains must name exactly {', '.join(self.names)}")

    # ---------------------------------------------------------------- parameters
    @property
    def names(self) -> tuple[str, ...]:
        return tuple(p.name for p in self.parameters)

    @property
    def bounds(self) -> dict[str, tuple[float, float]]:
        return {p.name: (0.0, p.upper) for p in self.parameters}

    @property
    def x_max(self) -> np.ndarray:
        return np.array([p.upper for p in self.parameters])

    def validate(self, params: dict[str, float]) -> dict[str, float]:
        """Check names (all required, none unknown) and values (finite); return {name: float} in order.

        Values outside [0, x_max] are allowed (an operator may probe them) — ν(x) prices them."""
        unknown = sorted(set(params) - set(self.names))
        if unknown:
            raise ValueError(f"scenario {self.name!r} has no parameter {', '.join(map(repr, unknown))}; "
                             f"its parameters are {', '.join(self.names)}")
        missing = [n for n in self.names if n not in params]
        if missing:
            raise ValueError(f"scenario {self.name!r} needs a value for {', '.join(missing)}")
        out = {}
        for n in self.names:
            try:
                v = float(params[n])
            except (TypeError, ValueError):
                raise ValueError(f"parameter {n!r}: {params[n]!r} is not a number") from None
            if not np.isfinite(v):
                raise ValueError(f"parameter {n!r}: {v} is not finite")
            out[n] = v
        return out

    def vector(self, params: dict[str, float]) -> np.ndarray:
        p = self.validate(params)
        return np.array([p[n] for n in self.names])

    def gain_matrix(self, params: dict[str, float]) -> GainMatrix:
        """K_a = fixed gains + Σ_i sign_i x_i E[action_i, term_i], with the scenario's biases."""
        p = self.validate(params)
        gains = dict(self.fixed_gains)
        for par in self.parameters:
            key = (par.action, par.term)
            gains[key] = gains.get(key, 0.0) + par.sign * p[par.name]
        return GainMatrix(gains, self.bias)

    def limit_actions(self, u: np.ndarray) -> np.ndarray:
        """Clip the activation vector u (ACTION_COMPONENTS order) to the scenario's action limits."""
        u = np.array(u, dtype=float)
        for name, limit in self.action_limits.items():
            i = ACTION_INDEX[name]
            u[i] = min(max(u[i], -limit), limit)
        return u

    def penalty_of(self, params: dict[str, float]) -> float:
        return self.penalty(self.vector(params), self.x_max)

    def gait_config(self) -> GaitConfig:
        return dataclasses.replace(GaitConfig(), **self.gait)

    def zero(self) -> dict[str, float]:
        return {n: 0.0 for n in self.names}

    def with_sequence(self, **changes) -> "Scenario":
        """The same scenario with a changed walking sequence (e.g. a shorter walk for tests)."""
        return dataclasses.replace(self, sequence=dataclasses.replace(self.sequence, **changes))


# ---------------------------------------------------------------- shared settings
_LATERAL = PlaneConfig(mean_n=10, deadband_p=0.01, d_n=20, deadband_d=0.05)
_SAGITTAL = PlaneConfig(expected_offset=0.0, mean_n=10, deadband_p=0.01, d_n=8, deadband_d=0.0)
_FIXED_LATERAL = {("hip_x", "roll.p"): 0.3}
_LIMITS = {"ankle_y": 0.08, "arm_y": 1.2}

_EXPERT_DOC = ("Tuned by hand the way a person tunes a robot, one walk per setting and one gain at a "
               "time: P first, doubled from 0.1 until the walk fell, then two doublings back from the first "
               "fall as a safety margin; then D doubled from 0.025 at that P while each doubling improved "
               "the cost by at least 10%, keeping the best value seen.")

ANKLE_TILT_P = Parameter("ankle_tilt.p", 1.5, "ankle_y", "pitch.p",
                         doc="ankle tilt P gain: both feet's angle Y per rad of e_P,pitch")
ANKLE_TILT_D = Parameter("ankle_tilt.d", 0.3, "ankle_y", "pitch.d",
                         doc="ankle tilt D gain: rad of foot angle Y per rad/s of e_D,pitch")
ARM_SWING_P = Parameter("arm_swing.p", 6.0, "arm_y", "pitch.p",
                        doc="arm swing P gain: both arms' angle Y per rad of e_P,pitch")
ARM_SWING_D = Parameter("arm_swing.d", 1.5, "arm_y", "pitch.d", sign=-1.0,
                        doc="arm swing D gain: rad of arm angle Y forward per rad/s of e_D,pitch (the "
                        "arms' reaction torque at the shoulders pitches the trunk back: damping)")

ANKLE2D = Scenario(
    name="ankle2d",
    description="P and D gains of the ankle-tilt corrective action (sagittal), lateral plane held by fixed gains",
    parameters=(ANKLE_TILT_P, ANKLE_TILT_D),
    plane="pitch",
    expert={"ankle_tilt.p": 0.1, "ankle_tilt.d": 0.05},
    expert_doc=_EXPERT_DOC + " Measured (seed 0): P 0 → 38.2, 0.1 → 39.3, 0.2 → 40.2, 0.4 fell "
    "(so P 0.1); at P 0.1: D 0.025 → 32.5 (17% better), 0.05 → 32.1 (1%: stop). Over 5 repeats (seed 1) "
    "the expert costs 29.3, zero gains 31.7, the grid's best (0.75, 0.2) 17.9 (39% below the expert). "
    "Re-measured after the last gait retune (13 Dec 2026, sim, seed 0): P 0 → 37.4, 0.1 → 40.7, 0.2 → 33.2, "
    "0.4 fell (P 0.1 again); D 0.025 → 31.8, 0.05 → 33.0, so by the rule D would now be 0.025; on the "
    "emulated robot (default gap, seed 0) the two cost the same (31.81, 31.84; P 0.4 falls there too), "
    "so the shipped expert stays (0.1, 0.05). Over 5 repeats (seed 1): expert 29.5, zero 32.4, "
    "(0.75, 0.2) 18.4.",
    fixed_gains=_FIXED_LATERAL,
    feedback=FeedbackConfig(roll=_LATERAL, pitch=_SAGITTAL),
    action_limits=_LIMITS,
)

ARM_ANKLE4D = Scenario(
    name="arm_ankle4d",
    description="P and D gains of the arm-swing and ankle-tilt corrective actions (sagittal)",
    parameters=(ARM_SWING_P, ARM_SWING_D, ANKLE_TILT_P, ANKLE_TILT_D),
    plane="pitch",
    expert={"arm_swing.p": 0.1, "arm_swing.d": 0.0, "ankle_tilt.p": 0.1, "ankle_tilt.d": 0.05},
    expert_doc=_EXPERT_DOC + " Ankle gains from ankle2d's expert; then at them (seed 0): arm P 0 → 32.1, "
    "0.1 → 31.9 (< 10%: stop, keep 0.1); arm D 0.025 → 32.1 (worse: keep 0). Re-measured with the arm "
    "D sign and bounds of 13 Dec 2026: arm P 0 → 33.0, 0.1 → 32.3; arm D 0.025 → 33.3 (same choice).",
    fixed_gains=_FIXED_LATERAL,
    feedback=FeedbackConfig(roll=_LATERAL, pitch=_SAGITTAL),
    action_limits=_LIMITS,
)

SCENARIOS: dict[str, Scenario] = {s.name: s for s in (ANKLE2D, ARM_ANKLE4D)}


def get_scenario(name: str) -> Scenario:
    if name not in SCENARIOS:
        raise ValueError(f"unknown scenario {name!r}; known: {', '.join(SCENARIOS)}")
    return SCENARIOS[name]
