"""The open-loop gait in abstract space (Behnke 2006; the robot's cap_gait; REFERENCE.md §4) with the
corrective actions of the fused-angle feedback applied to it (Allgeuer & Behnke 2016; §6).

Gait phase φ ∈ (−π, π] advances by f·π·dt per cycle (f steps per second, one step = π). The left leg's
limb phase is φ, the right's φ + π; each limb's swing phase is [0, π] of its limb phase, the first DS rad
of it still in double support. Per leg, on top of the halt pose:

- leg lifting, φ ∈ [DS, π]: Δη = h sin(π(φ − DS)/(π − DS)), h = h₀ + h_v |v_x|; leg angle Y += k_l Δη;
- sagittal swing s(φ) = −cos(π(φ − DS)/(φ_stop − DS)) on [DS, φ_stop = π − 0.25], a linear return
  from +1 to −1 elsewhere; leg angle Y += −s · A_x with the step amplitude A_x = g_x · v_x (rad per m/s,
  the calibrated step gain: v_x is a speed in m/s), likewise leg angle X and Z for v_y and v_yaw;
- lateral hip swing: the trunk shifts over the support foot, both leg angles X −= A_h sin(φ_R + φ_h)
  (model frame, i.e. mirrored on the right), two half-sines over the two support phases;
- forward lean: leg angle Y += c_lean · v_x; arms swing opposite to the legs: arm Y += s · A_arm.

The velocity v follows the command (v_x, v_y, v_yaw) under per-axis acceleration limits.

Corrective actions (`CorrectiveActions`, suffix x = the lateral / roll component, y = the sagittal /
pitch component). Each is signed so that a *positive* value counteracts a *positive* fused angle
(pitch > 0: trunk leans forward; roll > 0: trunk leans to the right, −y) — feedback gains are positive:

- arm: both arms rotate by +arm_x about the model's +x axis (to the left) and by +arm_y about +y (back);
- hip: both legs *and* feet rotate rigidly about the hip by +hip_x / +hip_y (with the feet on the ground
  the trunk rotates by −hip);
- ankle: both feet's angles += ankle_x / ankle_y (model frame) — tilts the trunk back;
- support_foot: as ankle, on the support foot only, ramped in over 0.5 rad of phase into its support
  phase (and out over the last 0.5 rad);
- com: the feet move by d = 0.015 tanh(u / 0.015) m relative to the trunk — forward by d(com_y),
  to the right (−y) by d(com_x) — so the trunk moves back over its support.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simreal.workers.gait.abstract import SIDES, ArmPose, LegPose, pose_to_joints
from simreal.workers.gait.actions import CorrectiveActions, ZERO_ACTIONS

TWO_PI = 2.0 * np.pi


@dataclass
class GaitConfig:
    """Gait parameters (angles rad, lengths m, speeds m/s or rad/s, frequency steps/s).

    Halt pose, frequency, double support and step height from REFERENCE.md §4 with the changes the
    feasibility study needed (§8). Step-length calibration: the stance leg sweeps 2A·π/(2π − (φ_stop −
    DS)) ≈ 1.575 A of leg angle per step, so v = 1.575 A f L suggests g_x = 1/(1.575 f L) ≈ 0.68 rad per
    m/s (L = 0.39 m); that covered 72% of the command (0.214 m/s at 0.3, the feet slip and the trunk
    lags). g_x = 0.9 covers 95%: measured 0.283 / 0.183 / 0.092 m/s at 0.3 / 0.2 / 0.1 m/s commanded
    (over the 7 s forward phase including the acceleration ramp; 5 seeds each).
    """

    frequency: float = 2.4
    double_support: float = 0.6
    swing_stop_offset: float = 0.25
    halt_extension: float = 0.03
    halt_leg_x: float = 0.06
    halt_leg_y: float = 0.075
    halt_foot_y: float = -0.034
    halt_arm_extension: float = 0.09
    halt_arm_x: float = 0.17
    halt_arm_y: float = -0.15
    step_height: float = 0.043
    step_height_per_speed: float = 0.08
    lift_pitch: float = 0.0  # the reference's 0.75 slowed and shortened the steps here
    step_gain_x: float = 0.9  # rad of swing amplitude per m/s of forward speed (calibrated)
    step_gain_y: float = 0.5
    step_gain_yaw: float = 0.15
    hip_swing: float = 0.068  # with the phase: measured to keep the roll low at 1–5 ms steps alike
    hip_swing_phase: float = 0.37
    lean_per_speed: float = 0.05
    arm_swing_per_speed: float = 0.5
    max_speed: tuple[float, float, float] = (0.6, 0.15, 0.6)
    max_acceleration: tuple[float, float, float] = (0.3, 0.2, 0.5)
    support_ramp: float = 0.5
    com_limit: float = 0.015
    leg_lever: float = 0.39  # hip to ankle at the halt extension: foot offset → leg angle


def _wrap(phi: float) -> float:
    """Wrap to (−π, π]."""
    return float(np.pi - np.mod(np.pi - phi, TWO_PI))


class OpenLoopGait:
    """Open-loop gait generator: `step()` once per control cycle returns the joint targets."""

    def __init__(self, config: GaitConfig | None = None) -> None:
        self.config = config or GaitConfig()
        self.reset()

    def reset(self) -> None:
        self._phase = 0.0
        self._velocity = np.zeros(3)
        self.legs = {side: self._halt_leg() for side in SIDES}
        self.arms = {side: self._halt_arm() for side in SIDES}

    @property
    def phase(self) -> float:
        """Gait phase φ ∈ (−π, π]; the left leg swings on [0, π]."""
        return self._phase

    @property
    def velocity(self) -> np.ndarray:
        """The acceleration-limited gait velocity (v_x, v_y, v_yaw) currently walked."""
        return self._velocity.copy()

    def support_side(self) -> str:
        """The leg in (single) support: the right while the left swings."""
        return "right" if 0.0 <= self._phase <= np.pi else "left"

    def halt_positions(self) -> np.ndarray:
        """Joint targets of the halt pose (the start pose of a trial)."""
        return pose_to_joints({s: self._halt_leg() for s in SIDES}, {s: self._halt_arm() for s in SIDES})

    def step(self, dt: float, command: tuple[float, float, float] = (0.0, 0.0, 0.0),
             actions: CorrectiveActions = ZERO_ACTIONS) -> np.ndarray:
        """Advance by dt (s) towards the velocity command and return the joint targets (rad)."""
        c = self.config
        target = np.clip(np.asarray(command, dtype=float), -np.asarray(c.max_speed), c.max_speed)
        limit = np.asarray(c.max_acceleration) * dt
        self._velocity += np.clip(target - self._velocity, -limit, limit)
        self._phase = _wrap(self._phase + c.frequency * np.pi * dt)
        vx, vy, vyaw = self._velocity
        for side in SIDES:
            limb = self._limb_phase(side)
            self.legs[side] = self._leg(side, limb, vx, vy, vyaw, actions)
            self.arms[side] = self._arm(side, limb, vx, actions)
        return pose_to_joints(self.legs, self.arms)

    # ---------------------------------------------------------------- motion primitives
    def _limb_phase(self, side: str) -> float:
        """Limb phase in [0, 2π): the left leg's is φ, the right's φ + π."""
        offset = 0.0 if side == "left" else np.pi
        return float(np.mod(self._phase + offset, TWO_PI))

    def _halt_leg(self) -> LegPose:
        c = self.config
        return LegPose(extension=c.halt_extension, angle_x=c.halt_leg_x, angle_y=c.halt_leg_y,
                       foot_angle_y=c.halt_foot_y)

    def _halt_arm(self) -> ArmPose:
        c = self.config
        return ArmPose(extension=c.halt_arm_extension, angle_x=c.halt_arm_x, angle_y=c.halt_arm_y)

    def swing(self, limb: float) -> float:
        """Swing waveform s ∈ [−1, 1] of a limb phase in [0, 2π): −cos on the swing, linear return."""
        c = self.config
        start, stop = c.double_support, np.pi - c.swing_stop_offset
        if start <= limb <= stop:
            return float(-np.cos(np.pi * (limb - start) / (stop - start)))
        since = limb - stop if limb > stop else limb + TWO_PI - stop
        return float(1.0 - 2.0 * since / (TWO_PI - (stop - start)))

    def lift(self, limb: float, vx: float) -> float:
        """Extension added by leg lifting: h sin(π(φ − DS)/(π − DS)) on [DS, π], else 0."""
        c = self.config
        if not c.double_support <= limb <= np.pi:
            return 0.0
        h = c.step_height + c.step_height_per_speed * abs(vx)
        return float(h * np.sin(np.pi * (limb - c.double_support) / (np.pi - c.double_support)))

    def support_weight(self, limb: float) -> float:
        """Ramp ∈ [0, 1] of the support-foot tilt: in over 0.5 rad into the support phase [π, 2π), out
        over its last 0.5 rad."""
        into = limb - np.pi
        if into < 0.0:
            return 0.0
        r = self.config.support_ramp
        return float(min(1.0, into / r, (np.pi - into) / r))

    def _leg(self, side: str, limb: float, vx: float, vy: float, vyaw: float,
             a: CorrectiveActions) -> LegPose:
        c = self.config
        m = 1.0 if side == "left" else -1.0  # model-frame x rotation → this side's abstract X
        leg = self._halt_leg()
        lift = self.lift(limb, vx)
        s = self.swing(limb)
        leg.extension += lift
        leg.angle_y += c.lift_pitch * lift - s * c.step_gain_x * vx + c.lean_per_speed * vx
        leg.angle_x += m * (s * c.step_gain_y * vy)  # feet swing towards +y for v_y > 0
        leg.angle_z += m * (s * c.step_gain_yaw * vyaw)
        right_limb = self._limb_phase("right")
        leg.angle_x -= m * c.hip_swing * np.sin(right_limb + c.hip_swing_phase)
        # corrective actions, in the model frame (m mirrors x onto this side's abstract X)
        leg.angle_x += m * a.hip_x
        leg.angle_y += a.hip_y
        w = self.support_weight(limb)
        leg.foot_angle_x += m * (a.hip_x + a.ankle_x + w * a.support_foot_x)
        leg.foot_angle_y += a.hip_y + a.ankle_y + w * a.support_foot_y
        forward = c.com_limit * np.tanh(a.com_y / c.com_limit)
        rightward = c.com_limit * np.tanh(a.com_x / c.com_limit)
        leg.angle_y -= forward / c.leg_lever
        leg.angle_x -= m * rightward / c.leg_lever
        return leg

    def _arm(self, side: str, limb: float, vx: float, a: CorrectiveActions) -> ArmPose:
        c = self.config
        m = 1.0 if side == "left" else -1.0
        arm = self._halt_arm()
        arm.angle_y += self.swing(limb) * c.arm_swing_per_speed * vx + a.arm_y
        arm.angle_x += m * a.arm_x
        return arm
