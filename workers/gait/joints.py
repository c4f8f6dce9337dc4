"""The joint layout of the igus Humanoid Open Platform (REFERENCE.md §3), shared by every plant.

Joint order is the order of `JOINTS`; joint-space vectors (targets, positions) are arrays in that order.
Angles are in radians in the model's convention: both legs use the same axes (hip yaw +z, hip roll +x,
hip pitch/knee/ankle pitch +y, ankle roll +x; shoulder pitch +y, shoulder roll +x, elbow +y, neck yaw +z,
head pitch +y). The hardware's mirrored mounting is a per-servo sign, applied only by the serial plant.
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Joint:
    name: str
    servo_id: int  # Dynamixel ID: right odd, left even, 19 neck yaw, 20 head pitch
    servo: str  # "MX-64" or "MX-106"
    stall_torque_nm: float  # at 12 V


def _j(name: str, servo_id: int, servo: str) -> Joint:
    return Joint(name, servo_id, servo, {"MX-64": 6.0, "MX-106": 8.4}[servo])


JOINTS: tuple[Joint, ...] = (
    _j("right_shoulder_pitch", 1, "MX-64"),
    _j("left_shoulder_pitch", 2, "MX-64"),
    _j("right_shoulder_roll", 3, "MX-64"),
    _j("left_shoulder_roll", 4, "MX-64"),
    _j("right_elbow", 5, "MX-64"),
    _j("left_elbow", 6, "MX-64"),
    _j("right_hip_yaw", 7, "MX-64"),
    _j("left_hip_yaw", 8, "MX-64"),
    _j("right_hip_roll", 9, "MX-106"),
    _j("left_hip_roll", 10, "MX-106"),
    _j("right_hip_pitch", 11, "MX-106"),
    _j("left_hip_pitch", 12, "MX-106"),
    _j("right_knee", 13, "MX-106"),
    _j("left_knee", 14, "MX-106"),
    _j("right_ankle_pitch", 15, "MX-106"),
    _j("left_ankle_pitch", 16, "MX-106"),
    _j("right_ankle_roll", 17, "MX-106"),
    _j("left_ankle_roll", 18, "MX-106"),
    _j("neck_yaw", 19, "MX-64"),
    _j("head_pitch", 20, "MX-64"),
)

JOINT_NAMES: tuple[str, ...] = tuple(j.name for j in JOINTS)
JOINT_INDEX: dict[str, int] = {name: i for i, name in enumerate(JOINT_NAMES)}
SERVO_IDS: tuple[int, ...] = tuple(j.servo_id for j in JOINTS)
N_JOINTS = len(JOINTS)
