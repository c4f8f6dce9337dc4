"""The emulated robot's body: the sim worker's `PyBulletPlant`, configured with the reality gap.

What the plant does not give directly, the backend derives: the trunk's specific force (what the CM730's
accelerometer measures) from the CoM velocity by a backward difference over one control period,

    f_body = Rᵀ ((v_k − v_{k−1}) / Δt + (0, 0, g)),     Δt = CONTROL_DT,

and the gyro as the mean angular velocity over the period, from the orientations at its ends,

    ω_body = 2 log(q_{k−1}⁻¹ ⊗ q_k) / Δt,

as a MEMS gyro behind its anti-aliasing low-pass gives (the instantaneous rate sampled at 100 Hz
aliases the foot impacts: integrated, it drifted ≈ 0.08 rad in a 10 s walk; the mean rate integrates
to the true orientation). The plant's own sensor noise is off (`RealityGap.to_sim_config`).
"""
from __future__ import annotations

import numpy as np

from simreal.workers.gait.plant import CONTROL_DT, JointCommand
from simreal.workers.robot.emulated import BodyState
from simreal.workers.robot.gap import DEFAULT_GAP, RealityGap


class PyBulletBackend:
    def __init__(self, gap: RealityGap = DEFAULT_GAP, seed: int = 0) -> None:
        from simreal.workers.sim.pybullet_plant import PyBulletPlant, rotate

        self._rotate = rotate
        self.sim = gap.to_sim_config()
        self.plant = PyBulletPlant(self.sim, seed=seed)
        self.seed = seed
        self.trials = 0
        self._v_prev = np.zeros(3)
        self._q_prev = np.array([1.0, 0.0, 0.0, 0.0])
        self.last = None

    def _state(self, reading, first: bool = False) -> BodyState:
        q = np.asarray(reading.extra["true_orientation"])
        v = np.asarray(reading.extra["base_velocity"])
        a = np.zeros(3) if first else (v - self._v_prev) / CONTROL_DT
        gyro = np.asarray(reading.gyro) if first else _mean_rate(self._q_prev, q, CONTROL_DT)
        self._v_prev, self._q_prev = v, q
        f_body = self._rotate(q, a + np.array([0.0, 0.0, self.sim.gravity]), inverse=True)
        extra = {"base_position": reading.extra["base_position"], "trunk_height": reading.trunk_height,
                 "t": reading.t}
        return BodyState(q, gyro, f_body, reading.joint_positions, extra)

    def reset(self) -> BodyState:
        # a new perturbation draw per stand-up, reproducible from the fake robot's seed
        reading = self.plant.reset(seed=self.seed * 1000 + self.trials)
        self.trials += 1
        self.last = self._state(reading, first=True)
        return self.last

    def step(self, targets: np.ndarray, stiffness: np.ndarray) -> BodyState:
        self.plant.write(JointCommand(np.asarray(targets, float), np.asarray(stiffness, float)))
        self.last = self._state(self.plant.read())
        return self.last

    def close(self) -> None:
        self.plant.close()


def _mean_rate(q0: np.ndarray, q1: np.ndarray, dt: float) -> np.ndarray:
    """Body-frame angular velocity that turns q0 into q1 in dt: 2 log(q0⁻¹ ⊗ q1) / dt."""
    from simreal.workers.robot.attitude import quat_multiply

    d = quat_multiply(np.array([q0[0], -q0[1], -q0[2], -q0[3]]), q1)
    if d[0] < 0:
        d = -d  # the short way round
    s = float(np.linalg.norm(d[1:]))
    if s < 1e-12:
        return 2.0 * d[1:] / dt
    return 2.0 * np.arctan2(s, d[0]) * d[1:] / s / dt
