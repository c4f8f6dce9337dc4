"""Corrective actions: the activation values u = K_a e that the feedback adds to the open-loop gait.

The five corrective actions of the fused-angle feedback gait (Allgeuer & Behnke 2016; REFERENCE.md §6),
each with a lateral (x, roll) and a sagittal (y, pitch) component. The feedback pipeline produces them;
the open-loop gait applies them to its abstract pose the way the reference gait does:

- arm: added to both arms' angle X/Y (rad);
- hip: added to the leg and foot angles (rad);
- support_foot: foot angle of the support foot, ramped in over 0.5 rad of phase into support (rad);
- ankle: continuous foot-angle tilt of both feet (rad);
- com: CoM shift as foot position x/y (m), soft-limited to ±0.015 m.
"""
from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

ACTION_NAMES = ("arm", "hip", "support_foot", "ankle", "com")


@dataclass
class CorrectiveActions:
    arm_x: float = 0.0
    arm_y: float = 0.0
    hip_x: float = 0.0
    hip_y: float = 0.0
    support_foot_x: float = 0.0
    support_foot_y: float = 0.0
    ankle_x: float = 0.0
    ankle_y: float = 0.0
    com_x: float = 0.0
    com_y: float = 0.0

    def as_array(self) -> np.ndarray:
        return np.array([getattr(self, f.name) for f in fields(self)])

    @classmethod
    def from_array(cls, values: np.ndarray) -> "CorrectiveActions":
        return cls(*(float(v) for v in values))


ZERO_ACTIONS = CorrectiveActions()
