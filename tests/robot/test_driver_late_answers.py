"""The driver on a line that misbehaves in time: a device's late answer must not pass for the next request's
answer, and a line that never falls silent must still time out.

A scripted CM730 bus on a real pseudo-terminal: it leaves one bulk read unanswered past the host's
timeout, then answers it the moment the next request arrives (the late answer), and answers the next
request itself only as late as its bytes take on the wire. Protocol 1.0 has no sequence number, so only
the line's baud rate tells the two answers apart (driver.py's module docstring)."""
from __future__ import annotations

import os
import select
import threading
import time
import tty

import pytest

from simreal.workers.gait.joints import SERVO_IDS
from simreal.workers.robot import protocol1 as p1
from simreal.workers.robot import registers as reg
from simreal.workers.robot.driver import Cm730Driver

# A slow line (the pty itself ignores the rate): a true answer then needs > 0.1 s on the wire, so the
# late answer, written at once, is far inside the bound on a loaded machine too.
BAUD = 9600
TIMEOUT = 0.6  # above the whole cycle's 263 bytes at 9600 baud (0.27 s)


def _answers(request: bytes, position: int) -> bytes:
    """Status packets for every device a BULK_READ asks, servo positions all `position`."""
    packet = p1.parse_packet(request)
    out = b""
    for device_id, _address, length in p1.parse_bulk_read(packet.params):
        params = bytes(length) if device_id == reg.CM730_ID else bytes((position & 0xFF, position >> 8))
        out += p1.build_packet(device_id, 0, params)
    return out


class ScriptedBus:
    """Answers the k-th bulk read with positions 1000 + k: never the first one in time, the first one
    (late) as soon as the second arrives, and the second after its wire time."""

    def __init__(self) -> None:
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.slave_name = os.ttyname(slave)
        self._slave = slave
        self.requests: list[bytes] = []
        self._thread = threading.Thread(target=self._serve, daemon=True)
        self._stop = threading.Event()
        self._thread.start()

    def _serve(self) -> None:
        parser = p1.StreamParser()
        while not self._stop.is_set():
            if not select.select([self.master], [], [], 0.05)[0]:
                continue
            data = os.read(self.master, 4096)
            for packet in parser.feed(data):
                request = packet.encode()
                self.requests.append(request)
                k = len(self.requests)
                if k == 2:
                    os.write(self.master, _answers(self.requests[0], 1000 + 1))  # the late answer
                    time.sleep((len(request) + len(_answers(request, 0))) * 10 / BAUD)
                if k >= 2:
                    os.write(self.master, _answers(request, 1000 + k))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=5)
        os.close(self.master)
        os.close(self._slave)


@pytest.fixture
def bus():
    b = ScriptedBus()
    yield b
    b.close()


def test_a_late_answer_is_not_taken_for_the_next_cycle(bus):
    driver = Cm730Driver.open(bus.slave_name, baud=BAUD, timeout=TIMEOUT)
    try:
        first = driver.read_cycle()
        assert first.positions == {} and first.imu_block is None  # unanswered in time
        second = driver.read_cycle()
        # the late answer (1001) arrived first and complete; the true one is 1002
        assert second.positions == {sid: 1002 for sid in SERVO_IDS}
        assert second.imu_block is not None
        assert driver.stats.stale_replies == 1 + len(SERVO_IDS)
        third = driver.read_cycle()  # after a complete cycle no packet is doubted
        assert third.positions == {sid: 1003 for sid in SERVO_IDS}
        assert driver.stats.stale_replies == 1 + len(SERVO_IDS)
    finally:
        driver.close()


def test_without_a_line_rate_nothing_is_dropped(bus):
    """A transport that answers at once (the in-process loopback) has no bound: the check is off."""
    driver = Cm730Driver(Cm730Driver.open(bus.slave_name, baud=BAUD).port, timeout=TIMEOUT)
    try:
        assert driver.read_cycle().positions == {}
        assert driver.read_cycle().positions == {sid: 1001 for sid in SERVO_IDS}  # what the old driver did
        assert driver.stats.stale_replies == 0
    finally:
        driver.close()


@pytest.mark.parametrize("rate", ["0", "-1"])
def test_the_fake_robot_answers_no_sooner_than_a_bus_can(tmp_path, rate):
    """An answer at once (the old `--wire-baud 0`) would be dropped as late after every missed cycle."""
    import subprocess
    import sys

    out = subprocess.run([sys.executable, "-m", "simreal.cli", "fake-robot", "--link", str(tmp_path / "tty"),
                          "--wire-baud", rate], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and "--wire-baud must be > 0" in out.stderr, out.stderr
    assert not (tmp_path / "tty").exists()


class _NoisyLine:
    """A line that never falls silent: every read returns noise (a loose ground, a flooding device)."""

    in_waiting = 64

    def write(self, data: bytes) -> None:
        pass

    def read(self, n: int) -> bytes:
        return b"\x5a" * n

    def reset_input_buffer(self) -> None:
        pass

    def close(self) -> None:
        pass


def test_a_line_that_never_falls_silent_still_times_out():
    """The deadline was looked at only after an empty read: on a line that always had bytes, a cycle never
    ended (the 100 Hz loop hung, its watchdog with it)."""
    import threading

    driver = Cm730Driver(_NoisyLine(), timeout=0.01)
    done = threading.Event()
    reading: list = []
    worker = threading.Thread(target=lambda: (reading.append(driver.read_cycle()), done.set()), daemon=True)
    worker.start()
    assert done.wait(30), "read_cycle never returned"
    assert reading[0].positions == {} and reading[0].imu_block is None
    assert driver.stats.timeouts == 1 and driver.parser.discarded > 0
