"""`PyBulletPlant`: the simulated robot behind the `Plant` interface (read → update → write at 100 Hz).

One `write()` advances the physics by `CONTROL_DT` = `substeps` fixed steps of `time_step`. The servos
are PyBullet position motors: PyBullet solves them as a velocity constraint, so the stiffness they give
is ∝ positionGain / dt, and positionGain = `position_gain_per_s` · dt keeps it independent of the step
(REFERENCE.md §8). Torque (URDF effort, capped by `leg_torque_nm` / `arm_torque_nm`) and speed (servo
no-load speed) are limited per joint.

Numerics (fixed for a study: they are part of "the simulator"): a 5 ms step, 2 steps per control cycle,
30 solver iterations. Physics is ≈ 97% of a trial and a step costs ≈ 100 µs of collision and contact
work plus ≈ 3 µs per solver iteration, so the step length is what buys speed. Plant + open-loop gait in
one process, median of 3–5 ten-second walks (2-core machine, load ≈ 2): 1 ms / 50 iterations 4.7× real
time, 2 ms / 50 8.6×, 5 ms / 50 18.8×, 5 ms / 30 21.2× (per cycle: write 360 µs, read 55 µs, gait
55 µs). Behaviour (open-loop default walk at 0.3 m/s, default noise and pushes, 10 seeds): 5 ms / 30
0 falls, 0.285 m/s, roll₉₉ 0.08 rad; 5 ms / 50 0 falls, 0.273 m/s, 0.09; 2.5 ms / 50 0 falls,
0.285 m/s, 0.11; 1 ms / 50 1 fall (at 9.8 s), 0.315 m/s, 0.09. 20 iterations at 5 ms are too few (the
walk falls 10/10). The soles carry friction anchors (no creep) and torsional friction (no twisting on
point contacts).

The reality-gap knobs (`SimConfig`) model the simulator's intrinsic error and the robot engineer's fake
robot: masses and the trunk's CoM (baked into the generated URDF), friction, servo compliance, backlash,
command latency, orientation / gyro noise and bias, encoder quantization, ground tilt, pushes and a
perturbed start state. All randomness comes from one `numpy` Generator seeded by `seed` (independent
child streams for the start state, the pushes and the sensors), and `reset()` rebuilds the world with
`resetSimulation`, so a seed gives a bit-identical trajectory.
"""
from __future__ import annotations

import dataclasses
import math
import numbers
import os
import sys
import tempfile
import time
from dataclasses import dataclass, field

import numpy as np

from simreal.workers.gait.joints import JOINT_NAMES, JOINTS, N_JOINTS
from simreal.workers.gait.plant import CONTROL_DT, JointCommand, SensorState
from simreal.workers.sim.model import SERVO_SPEED_RAD_S, RobotModelConfig, build_urdf, sole_sphere_centres
from simreal.workers.sim.quiet_import import pybullet as p

Vec3 = tuple[float, float, float]
ENCODER_STEP = 2 * np.pi / 4096  # one Dynamixel tick


@dataclass
class SimConfig:
    """Numerics and reality gap of the simulation. Defaults: the settings the gait was tuned with.

    Numerics — `time_step` (s) must divide CONTROL_DT; `solver_iterations`; servo `position_gain_per_s`
    (positionGain = this · time_step) and `velocity_gain`; torque caps.
    Gap — `mass_scale` per link kind of `RobotModelConfig.masses` (e.g. {"thigh": 1.05}),
    `trunk_mass_scale`, `trunk_com_offset` (m, trunk frame), `foot_friction` / `ground_friction` (μ,
    PyBullet multiplies the two), `friction_anchor` (PyBullet's positional friction correction on the
    soles: without it the standing robot creeps ≈ 5 mm/s at a 5 ms step), `foot_spinning_friction`
    (the sole patch's torsional friction, which four point contacts lack: without it the feet twist
    and the heading drifts up to 1 rad in 7 s at finer numerics), `servo_gain_scale` (< 1 = more compliant),
    `backlash_rad` (total play),
    `command_latency_cycles`, orientation noise σ per cycle and per-trial bias σ (rad, small random
    rotations), gyro noise / bias σ (rad/s), `quantize_encoders`, `ground_tilt` (roll, pitch; rad),
    pushes (force range N, duration s, mean interval s ± 25%, direction "sagittal" | "lateral" |
    "random"; applied at the trunk CoM in the trunk's heading frame, random sign), start state σ (trunk
    tilt rad, joint offsets rad).
    """

    time_step: float = 0.005
    solver_iterations: int = 30
    position_gain_per_s: float = 30.0
    velocity_gain: float = 1.0
    leg_torque_nm: float = 8.0
    arm_torque_nm: float = 3.0
    gravity: float = 9.81

    mass_scale: dict[str, float] = field(default_factory=dict)
    trunk_mass_scale: float = 1.0
    trunk_com_offset: Vec3 = (0.0, 0.0, 0.0)
    foot_friction: float = 1.0
    ground_friction: float = 1.0
    friction_anchor: bool = True  # positional friction correction: without it a standing robot creeps
    foot_spinning_friction: float = 0.05  # torsional friction of a sole's contact patch (m)
    servo_gain_scale: float = 1.0
    backlash_rad: float = 0.0
    command_latency_cycles: int = 0
    orientation_noise_rad: float = 0.004
    orientation_bias_rad: float = 0.003
    gyro_noise_rad_s: float = 0.02
    gyro_bias_rad_s: float = 0.005
    quantize_encoders: bool = True
    ground_tilt: tuple[float, float] = (0.0, 0.0)
    push_force_n: tuple[float, float] = (1.0, 3.0)
    push_duration_s: float = 0.1
    push_interval_s: float = 2.0
    push_direction: str = "sagittal"
    start_tilt_rad: float = 0.01
    start_joint_offset_rad: float = 0.01

    def __post_init__(self) -> None:
        """Every field's type, sign and finiteness; a ValueError whose message starts with the field's name."""
        _real(self, "time_step", positive=True)
        ratio = CONTROL_DT / self.time_step
        if not math.isfinite(ratio) or round(ratio) < 1 or abs(ratio - round(ratio)) > 1e-9:  # ≥ 1 step per cycle
            raise ValueError(f"time_step {self.time_step} s must divide the control period {CONTROL_DT} s "
                             "(≥ 1 physics step per control cycle)")
        _whole(self, "solver_iterations", 1)
        _whole(self, "command_latency_cycles", 0)
        for name in ("position_gain_per_s", "leg_torque_nm", "arm_torque_nm", "gravity", "trunk_mass_scale",
                     "foot_friction", "ground_friction", "servo_gain_scale"):
            _real(self, name, positive=True)
        for name in ("velocity_gain", "foot_spinning_friction", "backlash_rad", "orientation_noise_rad",
                     "orientation_bias_rad", "gyro_noise_rad_s", "gyro_bias_rad_s", "push_duration_s",
                     "push_interval_s", "start_tilt_rad", "start_joint_offset_rad"):
            _real(self, name, nonneg=True)
        for name in ("friction_anchor", "quantize_encoders"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{name} must be true or false, not {getattr(self, name)!r}")
        if not isinstance(self.mass_scale, dict):
            raise ValueError(f"mass_scale must map link kinds to scale factors, not {self.mass_scale!r}")
        for kind, scale in self.mass_scale.items():
            if not isinstance(kind, str) or not _is_real(scale) or not (math.isfinite(scale) and scale > 0):
                raise ValueError(f"mass_scale: {kind!r} = {scale!r}; each scale must be a finite number > 0")
        _vector(self, "trunk_com_offset", 3)
        _vector(self, "ground_tilt", 2)
        lo, hi = _vector(self, "push_force_n", 2)
        if not 0 <= lo <= hi:
            raise ValueError(f"push_force_n {self.push_force_n}: need 0 ≤ min ≤ max")
        if not isinstance(self.push_direction, str) or self.push_direction not in ("sagittal", "lateral", "random"):
            raise ValueError(f"push_direction {self.push_direction!r}: use sagittal, lateral or random")

    @property
    def substeps(self) -> int:
        """Physics steps per control cycle."""
        return round(CONTROL_DT / self.time_step)

    def without_noise(self) -> "SimConfig":
        """The same numerics and gap with every random perturbation off (for deterministic checks)."""
        return dataclasses.replace(self, orientation_noise_rad=0.0, orientation_bias_rad=0.0,
                                   gyro_noise_rad_s=0.0, gyro_bias_rad_s=0.0, push_force_n=(0.0, 0.0),
                                   start_tilt_rad=0.0, start_joint_offset_rad=0.0)


def _is_real(value) -> bool:
    return isinstance(value, numbers.Real) and not isinstance(value, bool)


def _real(cfg: SimConfig, name: str, *, positive: bool = False, nonneg: bool = False) -> None:
    value = getattr(cfg, name)
    if not _is_real(value) or not math.isfinite(value) or (positive and value <= 0) or (nonneg and value < 0):
        need = " > 0" if positive else " ≥ 0" if nonneg else ""
        raise ValueError(f"{name} must be a finite number{need}, not {value!r}")


def _whole(cfg: SimConfig, name: str, least: int) -> None:
    value = getattr(cfg, name)
    if not isinstance(value, numbers.Integral) or isinstance(value, bool) or value < least:
        raise ValueError(f"{name} must be a whole number ≥ {least}, not {value!r}")


def _vector(cfg: SimConfig, name: str, n: int) -> tuple[float, ...]:
    """A field of n finite numbers (a list is accepted and stored as the tuple the field holds)."""
    value = getattr(cfg, name)
    if (not isinstance(value, (tuple, list)) or len(value) != n
            or not all(_is_real(v) and math.isfinite(v) for v in value)):
        raise ValueError(f"{name} must be {n} finite numbers, not {value!r}")
    value = tuple(float(v) for v in value)
    setattr(cfg, name, value)
    return value


def default_initial_positions() -> np.ndarray:
    """The default gait's halt pose: where a trial starts."""
    from simreal.workers.gait.open_loop import GaitConfig, OpenLoopGait

    return OpenLoopGait(GaitConfig()).halt_positions()


class PyBulletPlant:
    """The simulated robot. `gui=True` opens PyBullet's viewer, follows the robot with the camera and
    holds the simulation to real time so that a person can watch."""

    def __init__(self, sim: SimConfig | None = None, model: RobotModelConfig | None = None, seed: int = 0,
                 gui: bool = False, initial_positions: np.ndarray | None = None) -> None:
        self.sim = sim or SimConfig()
        base = model or RobotModelConfig()
        scale = dict(base.mass_scale)
        for kind, s in self.sim.mass_scale.items():
            if kind not in base.masses:
                raise ValueError(f"mass_scale: unknown link kind {kind!r}; known: {sorted(base.masses)}")
            scale[kind] = scale.get(kind, 1.0) * s
        scale["trunk"] = scale.get("trunk", 1.0) * self.sim.trunk_mass_scale
        com = tuple(np.add(base.trunk_com, self.sim.trunk_com_offset))
        self.model = dataclasses.replace(base, mass_scale=scale, trunk_com=com)
        self.seed = seed
        self.gui = gui
        self.initial_positions = (default_initial_positions() if initial_positions is None
                                  else np.asarray(initial_positions, dtype=float).copy())
        if self.initial_positions.shape != (N_JOINTS,):
            raise ValueError(f"initial_positions must have shape ({N_JOINTS},)")
        if gui and sys.platform.startswith("linux") and not os.environ.get("DISPLAY"):
            # PyBullet's GUI would end the whole process ("cannot connect to X server")
            raise RuntimeError("the PyBullet GUI needs a display (DISPLAY is not set); run without --gui")
        self._urdf_text = build_urdf(self.model)  # on disk only while PyBullet loads it (_load_body)
        self._client = p.connect(p.GUI if gui else p.DIRECT)
        self._body = -1
        self._t = 0.0
        self._stopped = False

    # ---------------------------------------------------------------- Plant interface
    def reset(self, seed: int | None = None) -> SensorState:
        """Rebuild the world, place the robot in its (perturbed) start pose and return the first reading."""
        if seed is not None:
            self.seed = seed
        root = np.random.default_rng(self.seed)
        start_rng, self._push_rng, self._sensor_rng = root.spawn(3)
        c, s = self._client, self.sim
        p.resetSimulation(physicsClientId=c)
        p.setPhysicsEngineParameter(fixedTimeStep=s.time_step, numSolverIterations=s.solver_iterations,
                                    numSubSteps=0, deterministicOverlappingPairs=1, physicsClientId=c)
        p.setGravity(0, 0, -s.gravity, physicsClientId=c)
        self._ground_normal, ground_q = _ground(s.ground_tilt)
        plane = p.createCollisionShape(p.GEOM_PLANE, physicsClientId=c)
        self._plane = p.createMultiBody(0, plane, baseOrientation=_xyzw(ground_q), physicsClientId=c)
        p.changeDynamics(self._plane, -1, lateralFriction=s.ground_friction, physicsClientId=c)
        self._body = self._load_body(c)
        self._index = {p.getJointInfo(self._body, i, physicsClientId=c)[1].decode(): i
                       for i in range(p.getNumJoints(self._body, physicsClientId=c))}
        self._ids = [self._index[n] for n in JOINT_NAMES]
        self._foot_links = {side: self._index[f"{side}_ankle_roll"] for side in ("left", "right")}
        for link in self._foot_links.values():
            p.changeDynamics(self._body, link, lateralFriction=s.foot_friction,
                             spinningFriction=s.foot_spinning_friction,
                             frictionAnchor=int(s.friction_anchor), physicsClientId=c)
        dyn = p.getDynamicsInfo(self._body, -1, physicsClientId=c)
        self._com_local = np.array(dyn[3])  # trunk CoM in the trunk frame (getBase… returns the CoM frame)
        self._max_force = np.array([min(j.stall_torque_nm, s.leg_torque_nm if _is_leg(j.name)
                                        else s.arm_torque_nm) for j in JOINTS])
        self._max_speed = np.array([SERVO_SPEED_RAD_S[j.servo] for j in JOINTS])

        q0 = self.initial_positions + start_rng.normal(0.0, s.start_joint_offset_rad, N_JOINTS)
        # the robot starts standing square on the (possibly tilted) ground, perturbed by a small tilt
        tilt = quat_multiply(ground_q, quat_from_rotvec(np.array([*start_rng.normal(0.0, s.start_tilt_rad, 2),
                                                                  0.0])))
        self._place(q0, tilt)
        self._orientation_bias = quat_from_rotvec(self._sensor_rng.normal(0.0, s.orientation_bias_rad, 3))
        self._gyro_bias = self._sensor_rng.normal(0.0, s.gyro_bias_rad_s, 3)
        self._next_push = self._draw_push_time(0.0)
        self._push_until, self._push_force = -1.0, np.zeros(3)
        self._queue: list[JointCommand] = []
        self._targets = q0.copy()
        self._t = 0.0
        self._wall0 = time.perf_counter()
        self._stopped = False
        self._init_motors(q0)
        self._apply(JointCommand(q0))
        return self.read()

    def read(self) -> SensorState:
        c = self._client
        com, q_xyzw = p.getBasePositionAndOrientation(self._body, physicsClientId=c)
        lin, ang = p.getBaseVelocity(self._body, physicsClientId=c)
        q = np.array([q_xyzw[3], q_xyzw[0], q_xyzw[1], q_xyzw[2]])
        origin = np.asarray(com) - rotate(q, self._com_local)
        s = self.sim
        noise = quat_from_rotvec(self._sensor_rng.normal(0.0, s.orientation_noise_rad, 3))
        measured_q = quat_multiply(quat_multiply(noise, self._orientation_bias), q)
        gyro = rotate(q, np.asarray(ang), inverse=True) + self._gyro_bias + self._sensor_rng.normal(
            0.0, s.gyro_noise_rad_s, 3)
        positions = np.array([st[0] for st in p.getJointStates(self._body, self._ids, physicsClientId=c)])
        if s.quantize_encoders:
            positions = np.round(positions / ENCODER_STEP) * ENCODER_STEP
        height = float(np.dot(self._ground_normal, origin))
        return SensorState(t=self._t, orientation=measured_q, gyro=gyro, joint_positions=positions,
                           trunk_height=height,
                           extra={"base_position": origin, "base_velocity": np.asarray(lin),
                                  "true_orientation": q})

    def write(self, command: JointCommand) -> None:
        """Queue the command (latency), apply the due one and step the physics by CONTROL_DT."""
        if self._body < 0:
            raise RuntimeError("reset() the plant before writing to it")
        positions, stiffness = np.asarray(command.positions, float), np.asarray(command.stiffness, float)
        if positions.shape != (N_JOINTS,) or stiffness.shape != (N_JOINTS,):
            raise ValueError(f"command positions and stiffness must have shape ({N_JOINTS},), got "
                             f"{positions.shape} and {stiffness.shape}")
        if not (np.all(np.isfinite(positions)) and np.all(np.isfinite(stiffness))):
            raise ValueError("command has a non-finite joint target or stiffness")
        # copy: a caller may reuse and mutate its arrays while the command waits out the latency
        self._queue.append(JointCommand(positions.copy(), stiffness.copy()))
        if len(self._queue) > self.sim.command_latency_cycles:
            self._apply(self._queue.pop(0))
        c = self._client
        for _ in range(self.sim.substeps):
            if self.sim.backlash_rad > 0 and not self._stopped:
                self._apply_backlash()
            self._push(self._t)
            p.stepSimulation(physicsClientId=c)
            self._t += self.sim.time_step
        self._t = round(self._t, 9)
        if self.gui:
            self._pace()

    def _pace(self) -> None:
        """GUI only: follow the robot with the camera and hold simulated time to wall time."""
        if round(self._t / CONTROL_DT) % 10 == 0:
            com, _ = p.getBasePositionAndOrientation(self._body, physicsClientId=self._client)
            p.resetDebugVisualizerCamera(1.2, 60, -15, com, physicsClientId=self._client)
        ahead = self._t - (time.perf_counter() - self._wall0)
        if ahead > 0:
            time.sleep(ahead)

    def safe_stop(self) -> None:
        """Torque off: every motor's force limit to zero (the sim robot collapses like the real one)."""
        try:
            self._stopped = True
            if self._body >= 0:
                for j in self._ids:
                    p.setJointMotorControl2(self._body, j, p.VELOCITY_CONTROL, force=0,
                                            physicsClientId=self._client)
        except p.error:
            pass

    def close(self) -> None:
        if self._client is not None:
            try:
                p.disconnect(physicsClientId=self._client)
            except p.error:
                pass
            self._client = None

    def _load_body(self, client: int) -> int:
        """Load the robot from its URDF, written to a temporary folder for the load alone: a pool process
        terminated mid-walk (a cancel, a timeout) leaves no folder behind."""
        with tempfile.TemporaryDirectory(prefix="simreal_urdf_") as folder:
            path = os.path.join(folder, "robot.urdf")
            with open(path, "w") as f:
                f.write(self._urdf_text)
            return p.loadURDF(path, flags=p.URDF_USE_INERTIA_FROM_FILE, physicsClientId=client)

    def __enter__(self) -> "PyBulletPlant":
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # ---------------------------------------------------------------- internals
    @property
    def body(self) -> int:
        """PyBullet body id of the robot (for diagnostics and the fake robot)."""
        return self._body

    @property
    def client(self) -> int:
        return self._client

    def foot_positions(self) -> dict[str, np.ndarray]:
        """World position of each ankle-roll (foot) frame, {"left": xyz, "right": xyz} (diagnostics)."""
        return {side: np.array(p.getLinkState(self._body, link, computeForwardKinematics=True,
                                              physicsClientId=self._client)[4])
                for side, link in self._foot_links.items()}

    def _place(self, q0: np.ndarray, tilt: np.ndarray) -> None:
        """Set the joints to q0 and put the trunk so that the lowest sole sphere just touches the ground."""
        c = self._client
        h0 = self.model.trunk_height_standing
        p.resetBasePositionAndOrientation(self._body, [0, 0, h0], _xyzw(tilt), physicsClientId=c)
        for j, q in zip(self._ids, q0):
            p.resetJointState(self._body, j, float(q), physicsClientId=c)
        lowest = np.inf
        for side, link in self._foot_links.items():
            pos, orn = p.getLinkState(self._body, link, computeForwardKinematics=True,
                                      physicsClientId=c)[4:6]
            qf = np.array([orn[3], orn[0], orn[1], orn[2]])
            for centre in sole_sphere_centres(self.model, side):
                point = np.asarray(pos) + rotate(qf, np.asarray(centre))
                lowest = min(lowest, float(np.dot(self._ground_normal, point)) - self.model.sole_sphere_radius)
        # the first placement put the CoM frame at (0, 0, h0); move it along the normal onto the ground
        com = np.array([0.0, 0.0, h0]) - (lowest - 1e-4) * self._ground_normal
        p.resetBasePositionAndOrientation(self._body, com.tolist(), _xyzw(tilt), physicsClientId=c)

    def _apply(self, command: JointCommand) -> None:
        self._targets = np.asarray(command.positions, dtype=float)
        self._stiffness = np.clip(np.asarray(command.stiffness, dtype=float), 0.0, 1.0)
        if not self._stopped:
            self._set_motors(self._targets)

    def _init_motors(self, targets: np.ndarray) -> None:
        """Position motors with the servos' speed limits. maxVelocity is only settable joint by joint
        and persists through later array calls, which cost ≈ 40 µs instead of ≈ 190 µs per cycle."""
        for i, j in enumerate(self._ids):
            p.setJointMotorControl2(self._body, j, p.POSITION_CONTROL, targetPosition=float(targets[i]),
                                    maxVelocity=float(self._max_speed[i]), physicsClientId=self._client)

    def _set_motors(self, targets: np.ndarray) -> None:
        s = self.sim
        kp = s.position_gain_per_s * s.time_step * s.servo_gain_scale
        k = self._stiffness
        p.setJointMotorControlArray(self._body, self._ids, p.POSITION_CONTROL, targetPositions=targets.tolist(),
                                    positionGains=(kp * k).tolist(), velocityGains=[s.velocity_gain] * N_JOINTS,
                                    forces=np.where(k > 0, self._max_force, 0.0).tolist(),
                                    physicsClientId=self._client)

    def _apply_backlash(self) -> None:
        """Gear play: the motor pulls the joint only once it leaves ±backlash/2 around the target."""
        half = self.sim.backlash_rad / 2
        q = np.array([st[0] for st in p.getJointStates(self._body, self._ids, physicsClientId=self._client)])
        self._set_motors(np.clip(q, self._targets - half, self._targets + half))

    def _draw_push_time(self, after: float) -> float:
        if self.sim.push_force_n[1] <= 0 or self.sim.push_interval_s <= 0:
            return np.inf
        return after + self.sim.push_interval_s * self._push_rng.uniform(0.75, 1.25)

    def _push(self, t: float) -> None:
        s, c = self.sim, self._client
        if t >= self._next_push:
            com, q_xyzw = p.getBasePositionAndOrientation(self._body, physicsClientId=c)
            yaw = 2 * np.arctan2(q_xyzw[2], q_xyzw[3])
            angle = {"sagittal": 0.0, "lateral": np.pi / 2,
                     "random": self._push_rng.uniform(-np.pi, np.pi)}[s.push_direction]
            magnitude = self._push_rng.uniform(*s.push_force_n) * self._push_rng.choice((-1.0, 1.0))
            self._push_force = magnitude * np.array([np.cos(yaw + angle), np.sin(yaw + angle), 0.0])
            self._push_until = t + s.push_duration_s
            self._next_push = self._draw_push_time(t)
        if t < self._push_until:
            com, _ = p.getBasePositionAndOrientation(self._body, physicsClientId=c)
            p.applyExternalForce(self._body, -1, self._push_force.tolist(), list(com), p.WORLD_FRAME,
                                 physicsClientId=c)


def _is_leg(name: str) -> bool:
    return any(k in name for k in ("hip", "knee", "ankle"))


def _xyzw(q: np.ndarray) -> list[float]:
    return [float(q[1]), float(q[2]), float(q[3]), float(q[0])]


def _ground(tilt: tuple[float, float]) -> tuple[np.ndarray, np.ndarray]:
    """Unit normal and orientation (w, x, y, z) of the ground plane tilted by (roll, pitch)."""
    roll, pitch = tilt
    q = quat_multiply(quat_from_rotvec(np.array([0.0, pitch, 0.0])), quat_from_rotvec(np.array([roll, 0.0, 0.0])))
    return rotate(q, np.array([0.0, 0.0, 1.0])), q


# ---------------------------------------------------------------- quaternions (w, x, y, z), body → world
def quat_multiply(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product a ⊗ b (apply b, then a)."""
    aw, ax, ay, az = a
    bw, bx, by, bz = b
    return np.array([aw * bw - ax * bx - ay * by - az * bz, aw * bx + ax * bw + ay * bz - az * by,
                     aw * by - ax * bz + ay * bw + az * bx, aw * bz + ax * by - ay * bx + az * bw])


def quat_from_rotvec(v: np.ndarray) -> np.ndarray:
    """q = (cos(|v|/2), sin(|v|/2) v/|v|): the rotation by |v| about v."""
    angle = float(np.linalg.norm(v))
    if angle < 1e-12:
        return np.array([1.0, *(0.5 * np.asarray(v))])
    return np.array([np.cos(angle / 2), *(np.sin(angle / 2) * np.asarray(v) / angle)])


def rotate(q: np.ndarray, v: np.ndarray, inverse: bool = False) -> np.ndarray:
    """R(q) v (or R(q)ᵀ v): v rotated from the body into the world frame (or back).

    v' = v + 2w (u × v) + 2 u × (u × v) with q = (w, u); written out because np.cross costs ≈ 40 µs.
    """
    w, x, y, z = (float(c) for c in q)
    if inverse:
        x, y, z = -x, -y, -z
    vx, vy, vz = (float(c) for c in v)
    tx, ty, tz = 2.0 * (y * vz - z * vy), 2.0 * (z * vx - x * vz), 2.0 * (x * vy - y * vx)
    return np.array([vx + w * tx + (y * tz - z * ty), vy + w * ty + (z * tx - x * tz),
                     vz + w * tz + (x * ty - y * tx)])
