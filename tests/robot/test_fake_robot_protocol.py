"""The fake robot over a real pseudo-terminal answers PING, READ, WRITE, SYNC_WRITE and BULK_READ packets
written by hand from the ROBOTIS protocol 1.0 spec (the expected bytes are worked out by hand too)."""
from __future__ import annotations

import time

import pytest
import serial


def _xfer(port: serial.Serial, request_hex: str, expect: int, timeout: float = 0.2) -> bytes:
    port.reset_input_buffer()
    port.write(bytes.fromhex(request_hex))
    data = b""
    deadline = time.monotonic() + timeout
    while len(data) < expect and time.monotonic() < deadline:
        data += port.read(expect - len(data))
    return data


@pytest.fixture
def port(fake_robot_factory):
    robot = fake_robot_factory("--backend", "simple")
    with serial.Serial(str(robot.link), 1_000_000, timeout=0.05) as s:
        yield s


def test_ping(port):
    # FF FF 01 02 01 CHK, CHK = ~(1 + 2 + 1) = 0xFB; status FF FF 01 02 00 ~(1 + 2) = 0xFC
    assert _xfer(port, "ff ff 01 02 01 fb", 6) == bytes.fromhex("ff ff 01 02 00 fc")
    # the CM730 at ID 200 = 0xC8: ~(C8 + 2) = 0x35
    assert _xfer(port, "ff ff c8 02 01 34", 6) == bytes.fromhex("ff ff c8 02 00 35")


def test_read_present_position_and_model(port):
    # READ id 1, address 36, 2 bytes: the simple model starts at the zero pose = tick 2048 = 00 08
    assert _xfer(port, "ff ff 01 04 02 24 02 d2", 8) == bytes.fromhex("ff ff 01 04 00 00 08 f2")
    # model number of servo 9 (MX-106 = 320 = 0x0140): READ id 9, address 0, 2 bytes
    assert _xfer(port, "ff ff 09 04 02 00 02 ee", 8) == bytes.fromhex("ff ff 09 04 00 40 01 b1")


def test_write_then_read_back(port):
    # WRITE id 1 LED (25) := 1 → empty status; READ it back
    assert _xfer(port, "ff ff 01 04 03 19 01 dd", 6) == bytes.fromhex("ff ff 01 02 00 fc")
    assert _xfer(port, "ff ff 01 04 02 19 01 de", 7) == bytes.fromhex("ff ff 01 03 00 01 fa")


def test_sync_write_is_silent_and_takes_effect(port):
    # the REFERENCE.md golden SYNC_WRITE: ids 1 and 2, [P 32, 0, goal 0x0800 / 0x07FF]
    assert _xfer(port, "ff ff fe 0e 83 1c 04 01 20 00 00 08 02 20 00 ff 07 ff", 1, timeout=0.05) == b""
    # READ id 2, goal position (30), 2 bytes → FF 07; CHK ~(2 + 4 + 0 + FF + 07) = 0xF3
    assert _xfer(port, "ff ff 02 04 02 1e 02 d7", 8) == bytes.fromhex("ff ff 02 04 00 ff 07 f3")


def test_bulk_read_answers_in_request_order(port):
    # the golden BULK_READ: CM730 block 24..50 (27 bytes), then servo 1 present position
    reply = _xfer(port, "ff ff fe 09 92 00 1b c8 18 02 01 24 44", (27 + 6) + (2 + 6))
    cm, servo = reply[:33], reply[33:]
    assert cm[:5] == bytes.fromhex("ff ff c8 1d 00")
    block = cm[5:-1]
    assert block[0] == 1  # 24: Dynamixel power on
    assert block[31 - 24] == 120  # battery 12.0 V
    assert block[32 - 24:38 - 24] == bytes(6)  # gyro X/Y/Z: 0 at rest
    # accelerometer Z = 9.81 / (8·9.81/65536) = 8192 = 0x2000 (little endian at 42)
    assert block[42 - 24:44 - 24] == bytes.fromhex("00 20")
    assert (~sum(cm[2:-1])) & 0xFF == cm[-1]
    assert servo == bytes.fromhex("ff ff 01 04 00 00 08 f2")


def test_broadcast_write_gets_no_status(port):
    # WRITE broadcast, LED (25) := 1: ~(FE + 4 + 3 + 19 + 1) = 0xDF... ~0x11F & FF = 0xE0
    assert _xfer(port, "ff ff fe 04 03 19 01 e0", 1, timeout=0.05) == b""
    assert _xfer(port, "ff ff 07 04 02 19 01 d8", 7) == bytes.fromhex("ff ff 07 03 00 01 f4")


def test_error_bits(port):
    # WRITE id 3 goal position := 5000 (0x1388) → range error (bit 3), nothing written
    assert _xfer(port, "ff ff 03 05 03 1e 88 13 3b", 6) == bytes.fromhex("ff ff 03 02 08 f2")
    assert _xfer(port, "ff ff 03 04 02 1e 02 d6", 8)[5:7] == bytes.fromhex("00 08")
    # unknown instruction 0x09 → instruction error (bit 6)
    assert _xfer(port, "ff ff 03 02 09 f1", 6) == bytes.fromhex("ff ff 03 02 40 ba")
    # a PING with a wrong checksum → checksum error (bit 4)
    assert _xfer(port, "ff ff 01 02 01 00", 6) == bytes.fromhex("ff ff 01 02 10 ec")
    # write to a read-only cell (present position) → range error
    assert _xfer(port, "ff ff 01 05 03 24 00 00 d2", 6) == bytes.fromhex("ff ff 01 02 08 f4")


def test_unknown_id_is_silent(port):
    assert _xfer(port, "ff ff 32 02 01 ca", 1, timeout=0.05) == b""


def test_status_return_level_and_return_delay(port):
    # status return level (16) := 1 on servo 4: WRITE still acts but returns no status; READ answers
    # (the new level already governs this write's own status: none)
    assert _xfer(port, "ff ff 04 04 03 10 01 e3", 1, timeout=0.05) == b""
    assert _xfer(port, "ff ff 04 04 03 19 01 da", 1, timeout=0.05) == b""
    assert _xfer(port, "ff ff 04 04 02 19 01 db", 7) == bytes.fromhex("ff ff 04 03 00 01 f7")
    # return delay (5) := 250 on servo 5 (2 µs each = 0.5 ms) → its status comes no sooner than that
    assert _xfer(port, "ff ff 05 04 03 05 fa f4", 6) == bytes.fromhex("ff ff 05 02 00 f8")
    t0 = time.perf_counter()
    assert _xfer(port, "ff ff 05 02 01 f7", 6) == bytes.fromhex("ff ff 05 02 00 f8")
    assert time.perf_counter() - t0 >= 0.0005
