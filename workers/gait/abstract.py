"""Abstract leg and arm space → joint angles (Behnke 2006; the robot's cap_gait; REFERENCE.md §4).

An abstract leg is (extension η, leg angle X/Y/Z, foot angle X/Y): η ∈ [0, 1] shortens the hip→ankle
line to (1 − η) of its length, the leg angles are the roll/pitch/yaw of that line, the foot angles the
foot's roll/pitch relative to the trunk. With α = −acos(1 − η):

    hipYaw = Z,  hipRoll = X,  hipPitch = Y + α,  knee = −2α,  anklePitch = footY − Y + α,
    ankleRoll = footX − X

so that hipPitch + knee + anklePitch = footY and hipRoll + ankleRoll = footX. An abstract arm is
(extension η, angle X, angle Y); with α = +acos(1 − η): shoulderPitch = Y + α, shoulderRoll = X,
elbow = −2α.

Sides are symmetric in abstract space: X > 0 and Z > 0 point *outwards* on both sides. The left side's
outward is the model's positive rotation, so the right side mirrors X and Z (its joint angle is −X, −Z);
Y (pitch) is never mirrored. Y > 0 swings the limb backwards (the joints' +y axis).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simreal.workers.gait.joints import JOINT_INDEX, N_JOINTS

SIDES = ("left", "right")


@dataclass
class LegPose:
    extension: float = 0.0
    angle_x: float = 0.0
    angle_y: float = 0.0
    angle_z: float = 0.0
    foot_angle_x: float = 0.0
    foot_angle_y: float = 0.0


@dataclass
class ArmPose:
    extension: float = 0.0
    angle_x: float = 0.0
    angle_y: float = 0.0


def _mirror(side: str) -> float:
    if side not in SIDES:
        raise ValueError(f"side must be 'left' or 'right', not {side!r}")
    return 1.0 if side == "left" else -1.0


def leg_joints(pose: LegPose, side: str) -> dict[str, float]:
    """Joint angles (rad) of one leg for an abstract leg pose."""
    m = _mirror(side)
    eta = float(np.clip(pose.extension, 0.0, 1.0))
    alpha = -np.arccos(1.0 - eta)
    return {
        f"{side}_hip_yaw": m * pose.angle_z,
        f"{side}_hip_roll": m * pose.angle_x,
        f"{side}_hip_pitch": pose.angle_y + alpha,
        f"{side}_knee": -2.0 * alpha,
        f"{side}_ankle_pitch": pose.foot_angle_y - pose.angle_y + alpha,
        f"{side}_ankle_roll": m * (pose.foot_angle_x - pose.angle_x),
    }


def arm_joints(pose: ArmPose, side: str) -> dict[str, float]:
    """Joint angles (rad) of one arm for an abstract arm pose."""
    m = _mirror(side)
    eta = float(np.clip(pose.extension, 0.0, 1.0))
    alpha = np.arccos(1.0 - eta)
    return {
        f"{side}_shoulder_pitch": pose.angle_y + alpha,
        f"{side}_shoulder_roll": m * pose.angle_x,
        f"{side}_elbow": -2.0 * alpha,
    }


def leg_from_joints(joints: dict[str, float], side: str) -> LegPose:
    """The inverse of `leg_joints` (for η ∈ [0, 1])."""
    m = _mirror(side)
    alpha = -joints[f"{side}_knee"] / 2.0
    y = joints[f"{side}_hip_pitch"] - alpha
    x = m * joints[f"{side}_hip_roll"]
    return LegPose(extension=1.0 - np.cos(alpha), angle_x=x, angle_y=y, angle_z=m * joints[f"{side}_hip_yaw"],
                   foot_angle_x=m * joints[f"{side}_ankle_roll"] + x,
                   foot_angle_y=joints[f"{side}_ankle_pitch"] + y - alpha)


def pose_to_joints(legs: dict[str, LegPose], arms: dict[str, ArmPose], neck_yaw: float = 0.0,
                   head_pitch: float = 0.0) -> np.ndarray:
    """Joint targets in `joints.JOINTS` order from both sides' abstract legs and arms."""
    q = np.zeros(N_JOINTS)
    for side in SIDES:
        for name, value in {**leg_joints(legs[side], side), **arm_joints(arms[side], side)}.items():
            q[JOINT_INDEX[name]] = value
    q[JOINT_INDEX["neck_yaw"]] = neck_yaw
    q[JOINT_INDEX["head_pitch"]] = head_pitch
    return q
