"""The serial driver against the fake robot over a real pty: transactions, typed errors, the 100 Hz
cycle, and the register maps (custom and stock CM730 firmware)."""
from __future__ import annotations

import math

import numpy as np
import pytest

from simreal.workers.gait.joints import N_JOINTS, SERVO_IDS
from simreal.workers.robot import protocol1 as p1
from simreal.workers.robot import registers as reg
from simreal.workers.robot.driver import Cm730Driver, LinkError, LinkTimeout


@pytest.fixture
def driver(fake_robot_factory):
    fake = fake_robot_factory("--backend", "simple")
    d = Cm730Driver.open(str(fake.link))
    yield d
    d.close()


def test_ping_read_write(driver):
    assert driver.ping(reg.CM730_ID)
    assert all(driver.ping(sid) for sid in SERVO_IDS)
    assert not driver.ping(77)  # nobody there: a timeout after the retries, not an exception
    assert driver.stats.retries == driver.retries
    driver.write(5, reg.MX_GOAL_POSITION, [0x34, 0x0A])
    assert driver.read(5, reg.MX_GOAL_POSITION, 2) == bytes([0x34, 0x0A])


def test_status_errors_raise_typed_exceptions_naming_the_servo(driver):
    with pytest.raises(p1.RangeError, match="servo 7: range error"):
        driver.write(7, reg.MX_GOAL_POSITION, [0x88, 0x13])  # 5000 > 4095
    with pytest.raises(LinkTimeout, match="device 99"):
        driver.read(99, 0, 2)


def test_cycle_reads_imu_and_positions_and_writes_goals(driver):
    reading = driver.read_cycle()
    assert set(reading.positions) == set(SERVO_IDS)
    assert all(t == 2048 for t in reading.positions.values())
    acc = driver.map.acc_from_block(reading.imu_block)
    assert acc == pytest.approx([0, 0, 9.81], abs=0.01)
    goals = np.arange(2000, 2000 + N_JOINTS)
    driver.write_cycle(goals, np.full(N_JOINTS, 16))
    assert driver.read(SERVO_IDS[3], reg.MX_P_GAIN, 4) == bytes([16, 0, 2003 & 0xFF, 2003 >> 8])
    assert driver.bytes_per_cycle == 70 + (33 + 20 * 8) + 108


def test_dead_port_is_a_link_error(fake_robot_factory):
    fake = fake_robot_factory("--backend", "simple")
    d = Cm730Driver.open(str(fake.link))
    fake.kill()
    with pytest.raises(LinkError):
        for _ in range(5):
            d.read_cycle()
    d.close()
    with pytest.raises(LinkError, match="cannot open serial port"):
        Cm730Driver.open(str(fake.link) + ".nothing")


def test_stock_cm730_map_over_the_wire(fake_robot_factory):
    fake = fake_robot_factory("--backend", "simple", "--cm730", "stock")
    d = Cm730Driver.open(str(fake.link), cm_map=reg.STOCK_CM730)
    try:
        reading = d.read_cycle()
        assert len(reading.imu_block) == reg.STOCK_CM730.block_length
        # stock: 10-bit values centred at 512; upright: acc z ≈ +1 g, gyro ≈ 0
        assert d.map.acc_from_block(reading.imu_block) == pytest.approx([0, 0, 9.81], abs=0.08)
        assert d.map.gyro_from_block(reading.imu_block) == pytest.approx([0, 0, 0], abs=1e-9)
    finally:
        d.close()


@pytest.mark.parametrize("cm_map", [reg.CUSTOM_CM730, reg.STOCK_CM730])
def test_imu_scaling_round_trips(cm_map):
    omega, acc = np.array([0.5, -1.2, 2.0]), np.array([1.0, -3.0, 9.81])
    block = bytearray(cm_map.block_length)
    for address, counts in zip(cm_map.gyro + cm_map.acc, cm_map.gyro_to_counts(omega) + cm_map.acc_to_counts(acc)):
        block[address - cm_map.block_start:address - cm_map.block_start + 2] = cm_map.encode(counts)
    assert cm_map.gyro_from_block(bytes(block)) == pytest.approx(omega, abs=cm_map.gyro_scale)
    assert cm_map.acc_from_block(bytes(block)) == pytest.approx(acc, abs=cm_map.acc_scale)


def test_custom_scales_are_the_reference_values():
    assert reg.CUSTOM_CM730.gyro_scale == pytest.approx(math.pi / 180 * 500 / 65536)
    assert reg.CUSTOM_CM730.acc_scale == pytest.approx(8 * 9.81 / 65536)
    assert reg.CUSTOM_CM730.gyro == (32, 34, 36) and reg.CUSTOM_CM730.acc == (38, 40, 42)
    assert reg.STOCK_CM730.gyro == (42, 40, 38) and reg.STOCK_CM730.acc == (44, 46, 48)


def test_ticks_radians_with_mirroring_and_offsets():
    cal = reg.ServoCalibration(signs=tuple([-1] + [1] * (N_JOINTS - 1)),
                               offsets=tuple([0.1] + [0.0] * (N_JOINTS - 1)))
    q = np.linspace(-1.0, 1.0, N_JOINTS)
    ticks = cal.to_ticks(q)
    assert ticks[0] == round(2048 - (q[0] + 0.1) * 4096 / (2 * math.pi))  # mirrored and offset
    assert ticks[-1] == round(2048 + q[-1] * 4096 / (2 * math.pi))
    assert cal.to_radians(ticks) == pytest.approx(q, abs=reg.RAD_PER_TICK / 2 + 1e-12)
    assert reg.DEFAULT_CALIBRATION.to_ticks(np.full(N_JOINTS, 10.0)).max() == 4095  # clamped
    with pytest.raises(ValueError):
        reg.ServoCalibration(signs=(1,) * 3)
