"""The fake robot's reality gap: how the emulated robot differs from the simulation the sim worker runs.

MF-ES models the real cost as f_real(x) = f_sim(x) + ε(x) with ε a GP of its own (the paper's error
model). A gap that only added noise would give ε ≈ 0 and nothing to learn; these defaults are systematic
(they move the optimum), on top of sensor noise:

- a heavier trunk whose CoM sits forward of the model's (the robot's battery and cabling),
- more compliant servos with gear backlash, and three cycles (30 ms) of command latency: the serial
  bus's cycle, the CM730's relay and the servos' own position loop between a goal written and a joint
  moving (the sim applies a command in the cycle it is written),
- lower foot friction,
- an IMU with noise and bias, read through the attitude filter (the sim reads orientation directly).

The latency is what makes simulation alone visibly not enough: the ankle-tilt loop's delay grows, so
the P and D gains that the simulator can afford (its plateau at K_P 0.75–1.0, K_D 0.1–0.25) oscillate
or fall on the emulated robot, and its optimum moves to a softer P.

Measured on the dense grids of `python -m simreal.report.experiment_cli ankle2d --grid 7 --grid-repeats 3`
(7 × 7 over [0, 1.5] × [0, 0.3], 3 walks per point, 13 Dec 2026): the sim's arg-min (0.75, 0.2) costs
17.9 in the sim and 38.2 on the emulated robot; the real arg-min (0.5, 0.1) costs 20.3 there (sim 20.0);
the sim's whole plateau costs 25–80 on the robot (K_P 1.0, K_D 0.1: 2 falls in 3 walks). Zero gains:
30.6 sim, 35.8 real. Where both stand ε has mean +2.9 and std 15; the robot fell at 15 of 49 points,
the sim at 7. With one cycle of latency (this gap's first default) the transferred sim optimum cost
only 0.2 % more than the real optimum. `tests/robot/test_gap_moves_the_optimum.py` holds the ≥ 10 %
line; rerun the grids after changing the gait or this gap.

Load a different gap from TOML with `load_gap(path)`: a flat table of the fields below, or the same under
a `[gap]` table; unknown keys and wrong types are errors that name the key.
"""
from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path

Vec3 = tuple[float, float, float]


@dataclass(frozen=True)
class RealityGap:
    # body
    trunk_mass_scale: float = 1.10
    mass_scale: dict[str, float] = field(default_factory=dict)  # per link kind, e.g. {"thigh": 1.05}
    trunk_com_offset: Vec3 = (0.012, 0.0, 0.0)  # m, trunk frame (forward)
    foot_friction: float = 0.7
    ground_friction: float = 1.0
    ground_tilt: tuple[float, float] = (0.0, 0.0)  # rad (roll, pitch)
    # servos and bus
    servo_gain_scale: float = 0.75
    backlash_rad: float = 0.006
    command_latency_cycles: int = 3
    # IMU (applied by the emulation to the CM730's registers)
    gyro_noise_rad_s: float = 0.01
    gyro_bias_rad_s: float = 0.002  # after the start-up calibration (MPU-class gyro: ≈ 0.1 °/s)
    acc_noise_m_s2: float = 0.15
    # disturbances and start state, as in the simulation's defaults
    push_force_n: tuple[float, float] = (1.0, 3.0)
    push_duration_s: float = 0.1
    push_interval_s: float = 2.0
    push_direction: str = "sagittal"
    start_tilt_rad: float = 0.01
    start_joint_offset_rad: float = 0.01

    def __post_init__(self) -> None:
        if self.command_latency_cycles < 0:
            raise ValueError("gap: command_latency_cycles must be ≥ 0")
        for name in ("trunk_mass_scale", "foot_friction", "ground_friction", "servo_gain_scale"):
            if getattr(self, name) <= 0:
                raise ValueError(f"gap: {name} must be > 0")
        for name in ("backlash_rad", "gyro_noise_rad_s", "gyro_bias_rad_s", "acc_noise_m_s2"):
            if getattr(self, name) < 0:
                raise ValueError(f"gap: {name} must be ≥ 0")

    def to_sim_config(self):
        """The PyBullet configuration of the emulated body. Orientation and gyro noise are off there:
        the emulation applies its IMU model to the CM730's registers instead."""
        from simreal.workers.sim.pybullet_plant import SimConfig

        return SimConfig(
            mass_scale=dict(self.mass_scale), trunk_mass_scale=self.trunk_mass_scale,
            trunk_com_offset=tuple(self.trunk_com_offset), foot_friction=self.foot_friction,
            ground_friction=self.ground_friction, ground_tilt=tuple(self.ground_tilt),
            servo_gain_scale=self.servo_gain_scale, backlash_rad=self.backlash_rad,
            command_latency_cycles=self.command_latency_cycles,
            orientation_noise_rad=0.0, orientation_bias_rad=0.0, gyro_noise_rad_s=0.0, gyro_bias_rad_s=0.0,
            quantize_encoders=False,  # the servos' ticks quantize
            push_force_n=tuple(self.push_force_n), push_duration_s=self.push_duration_s,
            push_interval_s=self.push_interval_s, push_direction=self.push_direction,
            start_tilt_rad=self.start_tilt_rad, start_joint_offset_rad=self.start_joint_offset_rad,
        )


DEFAULT_GAP = RealityGap()
NO_GAP_FIELDS = ("trunk_mass_scale", "trunk_com_offset", "foot_friction", "servo_gain_scale", "backlash_rad",
                 "command_latency_cycles")


def _coerce(name: str, value, default):
    if isinstance(default, bool):
        ok = isinstance(value, bool)
    elif isinstance(default, int):
        ok = isinstance(value, int) and not isinstance(value, bool)
    elif isinstance(default, float):
        ok = isinstance(value, (int, float)) and not isinstance(value, bool)
        value = float(value) if ok else value
    elif isinstance(default, tuple):
        ok = (isinstance(value, list) and len(value) == len(default)
              and all(isinstance(v, (int, float)) and not isinstance(v, bool) for v in value))
        value = tuple(float(v) for v in value) if ok else value
    elif isinstance(default, dict):
        ok = isinstance(value, dict) and all(isinstance(v, (int, float)) for v in value.values())
        value = {str(k): float(v) for k, v in value.items()} if ok else value
    else:
        ok = isinstance(value, type(default))
    if not ok:
        raise ValueError(f"gap: {name} = {value!r} has the wrong type (expected like {default!r})")
    return value


def gap_from_dict(data: dict) -> RealityGap:
    if "gap" in data and isinstance(data["gap"], dict):
        data = data["gap"]
    defaults = {f.name: getattr(DEFAULT_GAP, f.name) for f in dataclasses.fields(RealityGap)}
    unknown = sorted(set(data) - set(defaults))
    if unknown:
        raise ValueError(f"gap: unknown key(s) {', '.join(unknown)}; known: {', '.join(sorted(defaults))}")
    return RealityGap(**{k: _coerce(k, v, defaults[k]) for k, v in data.items()})


def load_gap(path: str | Path | None) -> RealityGap:
    """The default gap for None, else the TOML file's (errors name the file and the key)."""
    if path is None:
        return DEFAULT_GAP
    path = Path(path)
    try:
        with path.open("rb") as f:
            data = tomllib.load(f)
    except OSError as exc:
        raise ValueError(f"cannot read gap file {path}: {exc}") from exc
    except tomllib.TOMLDecodeError as exc:
        raise ValueError(f"gap file {path} is not valid TOML: {exc}") from exc
    try:
        return gap_from_dict(data)
    except (ValueError, TypeError) as exc:
        raise ValueError(f"{path}: {exc}") from exc
