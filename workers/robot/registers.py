"""Register maps and unit conversions of the CM730 board and the Dynamixel MX servos (REFERENCE.md §7).

CM730 (ID 200): the igus robot's custom firmware is the default map — gyro X/Y/Z at 32/34/36 and
accelerometer X/Y/Z at 38/40/42 as signed 16-bit counts, one bulk-read block 24..50 (27 bytes):

    ω = counts · (π/180) · 500 / 65536  rad/s    (±250 °/s)
    a = counts · 8 · 9.81 / 65536       m/s²     (±4 g)

The stock ROBOTIS firmware is the option `STOCK_CM730`: gyro Z/Y/X at 38/40/42, accelerometer X/Y/Z at
44/46/48, 10-bit values centred at 512 (ranges as in the DARwIn-OP manual, ±1600 °/s and ±4 g — check
them against your board before use).

MX servos: 4096 ticks per revolution, 2048 = centre. A joint angle q (model convention, `joints.py`)
and the servo's position ticks p are related per servo by a sign s ∈ {+1, −1} (mirrored mounting) and an
offset o (rad, calibration):   p = 2048 + s · (q + o) · 4096 / (2π),   q = s · (p − 2048) · 2π / 4096 − o.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from simreal.workers.gait.joints import JOINTS, N_JOINTS, SERVO_IDS

CM730_ID = 200

# MX control table (RAM part used here; EEPROM 0..23).
MX_MODEL_NUMBER = 0
MX_ID = 3
MX_BAUD_RATE = 4
MX_RETURN_DELAY = 5
MX_STATUS_RETURN_LEVEL = 16
MX_TORQUE_ENABLE = 24
MX_LED = 25
MX_D_GAIN = 26
MX_I_GAIN = 27
MX_P_GAIN = 28
MX_GOAL_POSITION = 30
MX_MOVING_SPEED = 32
MX_TORQUE_LIMIT = 34
MX_PRESENT_POSITION = 36
MX_PRESENT_SPEED = 38
MX_PRESENT_LOAD = 40
MX_PRESENT_VOLTAGE = 42
MX_PRESENT_TEMPERATURE = 43
MX_TABLE_SIZE = 74

MX_DEFAULT_P_GAIN = 32  # Kp = P / 8
TICKS_PER_REV = 4096
CENTER_TICK = 2048
RAD_PER_TICK = 2 * math.pi / TICKS_PER_REV

MODEL_NUMBERS = {"MX-64": 310, "MX-106": 320, "CM730": 0x7300}


@dataclass(frozen=True)
class Cm730Map:
    """Where the CM730 keeps its IMU and how to turn its counts into SI units."""

    name: str
    block_start: int  # first address of the bulk-read block
    block_length: int
    dxl_power: int  # register that switches the servos' power
    gyro: tuple[int, int, int]  # addresses of gyro x, y, z (body frame)
    acc: tuple[int, int, int]  # addresses of accelerometer x, y, z
    signed16: bool  # True: signed 16-bit counts; False: 10-bit unsigned centred at `center`
    gyro_scale: float  # rad/s per count
    acc_scale: float  # m/s² per count
    center: int = 0
    table_size: int = 96

    def gyro_from_block(self, block: bytes) -> np.ndarray:
        return np.array([self._value(block, a) for a in self.gyro]) * self.gyro_scale

    def acc_from_block(self, block: bytes) -> np.ndarray:
        return np.array([self._value(block, a) for a in self.acc]) * self.acc_scale

    def gyro_to_counts(self, omega: np.ndarray) -> list[int]:
        return [self._counts(v / self.gyro_scale) for v in omega]

    def acc_to_counts(self, acc: np.ndarray) -> list[int]:
        return [self._counts(v / self.acc_scale) for v in acc]

    def encode(self, counts: int) -> bytes:
        """The two register bytes (little endian) of a count as the firmware stores it."""
        raw = counts & 0xFFFF if self.signed16 else counts
        return bytes((raw & 0xFF, (raw >> 8) & 0xFF))

    def _counts(self, value: float) -> int:
        if self.signed16:
            return int(np.clip(round(value), -32768, 32767))
        return int(np.clip(round(value) + self.center, 0, 1023))

    def _value(self, block: bytes, address: int) -> int:
        i = address - self.block_start
        raw = block[i] | (block[i + 1] << 8)
        if self.signed16:
            return raw - 0x10000 if raw & 0x8000 else raw
        return raw - self.center


CUSTOM_CM730 = Cm730Map(
    name="custom",
    block_start=24,
    block_length=27,  # 24..50
    dxl_power=24,
    gyro=(32, 34, 36),
    acc=(38, 40, 42),
    signed16=True,
    gyro_scale=(math.pi / 180) * 500 / 65536,
    acc_scale=8 * 9.81 / 65536,
)

STOCK_CM730 = Cm730Map(
    name="stock",
    block_start=24,
    block_length=26,  # 24..49
    dxl_power=24,
    gyro=(42, 40, 38),  # stock order in memory is Z, Y, X
    acc=(44, 46, 48),
    signed16=False,
    gyro_scale=(math.pi / 180) * 3200 / 1024,
    acc_scale=8 * 9.81 / 1024,
    center=512,
)

CM730_MAPS = {"custom": CUSTOM_CM730, "stock": STOCK_CM730}


def _default_signs() -> tuple[int, ...]:
    """This project's default mounting: the left side's pitch-axis servos and the right side's roll and
    yaw servos turn the other way from the model's axes (mirror-image mounting). Edit for a real robot."""
    signs = []
    for joint in JOINTS:
        name = joint.name
        pitch_like = name.endswith(("pitch", "knee", "elbow"))
        left = name.startswith("left_")
        right = name.startswith("right_")
        flipped = (left and pitch_like) or (right and not pitch_like)
        signs.append(-1 if flipped else 1)
    return tuple(signs)


@dataclass(frozen=True)
class ServoCalibration:
    """Per-servo sign and offset, in `joints.JOINTS` order. q = s·(p − 2048)·2π/4096 − o."""

    signs: tuple[int, ...] = field(default_factory=_default_signs)
    offsets: tuple[float, ...] = (0.0,) * N_JOINTS  # rad

    def __post_init__(self) -> None:
        if len(self.signs) != N_JOINTS or len(self.offsets) != N_JOINTS:
            raise ValueError(f"calibration needs {N_JOINTS} signs and offsets")
        if any(s not in (-1, 1) for s in self.signs):
            raise ValueError("servo signs must be +1 or -1")

    def to_ticks(self, q: np.ndarray) -> np.ndarray:
        """Joint angles (rad) → goal ticks, rounded and clamped to 0..4095."""
        s, o = np.asarray(self.signs), np.asarray(self.offsets)
        ticks = CENTER_TICK + s * (np.asarray(q, float) + o) / RAD_PER_TICK
        return np.clip(np.rint(ticks), 0, TICKS_PER_REV - 1).astype(int)

    def to_radians(self, ticks: np.ndarray) -> np.ndarray:
        s, o = np.asarray(self.signs), np.asarray(self.offsets)
        return s * (np.asarray(ticks, float) - CENTER_TICK) * RAD_PER_TICK - o


DEFAULT_CALIBRATION = ServoCalibration()


def stiffness_to_p_gain(stiffness: np.ndarray, nominal: int = MX_DEFAULT_P_GAIN) -> np.ndarray:
    """Stiffness in [0, 1] (1 = nominal P) → the MX P-gain byte (0..254)."""
    return np.clip(np.rint(np.clip(np.asarray(stiffness, float), 0.0, None) * nominal), 0, 254).astype(int)


def servo_ids() -> tuple[int, ...]:
    return SERVO_IDS
