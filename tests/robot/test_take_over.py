"""The stand-up's take-over from where the held robot stands, with bad position statuses on the line.

A man in the middle on a real pseudo-terminal between the serial plant and the real `simreal fake-robot`
process rewrites one servo's present-position statuses (with a checksum that holds, as 1 in 256 random
corruptions do, or as a servo in multi-turn mode reports) and records the goals the host sends. The
take-over's first goal is the present position: a bad one sent the servo half a turn in one cycle."""
from __future__ import annotations

import os
import select
import threading
import tty
from collections.abc import Callable

import numpy as np
import pytest
import serial

from simreal.workers.gait.joints import N_JOINTS
from simreal.workers.robot import protocol1 as p1
from simreal.workers.robot import registers as reg
from simreal.workers.robot.driver import Cm730Driver
from simreal.workers.robot.serial_plant import PlantFault, SerialPlant

SID = 3  # a servo in the middle of the bulk read's chain


class LineProxy:
    """host ⇄ pty ⇄ this thread ⇄ the fake robot's link; `rewrite(status) -> bytes` edits what the host gets."""

    def __init__(self, robot_link: str, rewrite: Callable[[p1.Packet], bytes]) -> None:
        self.rewrite = rewrite
        self.robot = serial.Serial(robot_link, 1_000_000, timeout=0)
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.port = os.ttyname(self.slave)
        self.sync_writes: list[tuple[int, dict[int, bytes]]] = []
        self._up, self._down = p1.StreamParser(), p1.StreamParser()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        rfd = self.robot.fileno()
        while not self._stop.is_set():
            readable = select.select([self.master, rfd], [], [], 0.05)[0]
            if self.master in readable:
                try:
                    data = os.read(self.master, 4096)
                except OSError:  # the host closed its side
                    data = b""
                for packet in self._up.feed(data):
                    if packet.id == p1.BROADCAST_ID and packet.code == p1.SYNC_WRITE:
                        self.sync_writes.append(p1.parse_sync_write(packet.params))
                if data:
                    self.robot.write(data)
            if rfd in readable:
                out = b"".join(self.rewrite(packet) for packet in self._down.feed(self.robot.read(4096)))
                if out:
                    os.write(self.master, out)

    def goals(self, sid: int) -> list[int]:
        """Goal ticks the host sent to `sid` (SYNC_WRITE at 28: P, 0, goal lo, goal hi)."""
        return [d[sid][2] | d[sid][3] << 8 for a, d in self.sync_writes if a == reg.MX_P_GAIN and sid in d]

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        self.robot.close()
        os.close(self.master)
        os.close(self.slave)


def _positions(values: Callable[[int, int], int]) -> Callable[[p1.Packet], bytes]:
    """A rewrite of servo SID's k-th position status (k from 1) to values(k, true ticks)."""
    seen = [0]

    def rewrite(packet: p1.Packet) -> bytes:
        if packet.id != SID or len(packet.params) != 2:
            return packet.encode()
        seen[0] += 1
        ticks = values(seen[0], packet.params[0] | packet.params[1] << 8)
        return p1.build_packet(packet.id, packet.code, bytes((ticks & 0xFF, ticks >> 8)))

    return rewrite


def _stand_up(fake, rewrite) -> tuple[SerialPlant, LineProxy]:
    proxy = LineProxy(str(fake.link), rewrite)
    plant = SerialPlant(Cm730Driver.open(proxy.port), safe_state="torque-off", start_pose=np.zeros(N_JOINTS),
                        ramp_s=0.05, settle_s=0.05)
    return plant, proxy


def _refused_before_any_goal(fake, rewrite, reason: str) -> None:
    """The stand-up fails with `reason` (a regex), no goal reached servo SID, and the robot is in its safe state."""
    plant, proxy = _stand_up(fake, rewrite)
    try:
        with pytest.raises(PlantFault, match=reason):
            plant.reset()
    finally:
        plant.close()
        proxy.close()
    assert proxy.goals(SID) == []
    assert plant.safe_state_reached


@pytest.mark.parametrize("bad", [0, 0xFFFF])  # bit 11 of 2048 flipped; a value no MX in joint mode reads
def test_one_corrupted_position_at_the_take_over_is_not_a_servos_first_goal(fake_robot_factory, bad):
    fake = fake_robot_factory("--backend", "simple")
    plant, proxy = _stand_up(fake, _positions(lambda k, true: bad if k == 1 else true))
    try:
        plant.reset()
    finally:
        plant.close()
        proxy.close()
    goals = proxy.goals(SID)
    assert goals and all(abs(g - reg.CENTER_TICK) <= 2 for g in goals), goals[:5]  # it stands at 2048


def test_a_servo_reading_beyond_one_turn_is_never_taken_over(fake_robot_factory):
    # multi-turn mode: steady, but no position; a goal clipped to 4095 would have driven it half a turn
    _refused_before_any_goal(fake_robot_factory("--backend", "simple"), _positions(lambda k, true: 5000),
                             f"no valid status from servo {SID}")


def test_positions_that_keep_jumping_stop_the_stand_up_before_any_goal(fake_robot_factory):
    _refused_before_any_goal(fake_robot_factory("--backend", "simple"),
                             _positions(lambda k, true: 500 + k * 700 % 3000),  # none like the last
                             f"servo {SID}'s position does not settle")


@pytest.mark.parametrize("counts", [0, 32767])  # a dead sensor; one stuck at full scale (+4 g)
def test_an_accelerometer_that_does_not_read_gravity_stops_the_stand_up_before_any_goal(fake_robot_factory, counts):
    """Held still, the CM730 must read gravity; a dead accelerometer's 0 was taken for upright (the filter's
    start), passed the upright check and walked on the gyro alone, the robot's tilt never measured."""
    m = reg.CUSTOM_CM730

    def rewrite(packet: p1.Packet) -> bytes:
        if packet.id != reg.CM730_ID or len(packet.params) != m.block_length:
            return packet.encode()
        block = bytearray(packet.params)
        for address in m.acc:
            block[address - m.block_start:address - m.block_start + 2] = m.encode(0)
        z = m.acc[2] - m.block_start
        block[z:z + 2] = m.encode(counts)
        return p1.build_packet(packet.id, packet.code, bytes(block))

    _refused_before_any_goal(fake_robot_factory("--backend", "simple"), rewrite,
                             r"accelerometer reads \|a\| = [0-9.]+ m/s² while the robot is held")
