"""Serial driver for the CM730 and its Dynamixel bus (protocol 1.0 over pyserial).

Transactions: write an instruction packet, then collect status packets from the stream parser until the
expected devices have answered or the timeout passes. PING/READ/WRITE retry on timeouts and on corrupt
replies; the 100 Hz cycle does not (a late cycle is worse than a missing one; the plant's watchdog
decides). One cycle (REFERENCE.md §7):

    BULK_READ   [CM730 IMU block 24..50] + [each servo: present position, address 36, 2 bytes]
    SYNC_WRITE  at address 28, 4 bytes per servo: [P gain, 0 (address 29), goal lo, goal hi]

The transport is anything with pyserial's `write`, `read`, `reset_input_buffer`, `in_waiting`, `close`
(a `serial.Serial`, or the in-process loopback used for faster-than-real-time evaluation).

Late answers: a device that misses a transaction's timeout may still answer, after the next request has
gone out, and its status would pass for the next answer (the same ID, the same length: protocol 1.0
carries no sequence number). The line's baud rate bounds how soon a true answer can be complete: the
request and the status packet itself must cross the wire first, 10 bits per byte. So after a transaction
with a device missing, a packet complete sooner than that after the next request is a late answer and is
dropped (`LinkStats.stale_replies`). The bound holds on a real bus and on the fake robot, which paces its
answers at the wire's rate; the clock errs only towards taking a packet (it is read after the bytes have
arrived). A late answer slower than the bound is not caught: at 1 Mbps the check covers ≈ 1 ms after
the request, where a late answer most often lands; the rest is the 100 Hz cycle's watchdog's to judge.
"""
from __future__ import annotations

import select
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
import serial

from simreal.workers.robot import protocol1 as p1
from simreal.workers.robot import registers as reg


class LinkTimeout(Exception):
    """No (complete) answer from a device within the timeout."""


class LinkError(Exception):
    """The serial port failed (unplugged, closed, the fake robot died)."""


@dataclass
class LinkStats:
    packets_sent: int = 0
    bytes_sent: int = 0
    bytes_received: int = 0
    timeouts: int = 0
    retries: int = 0
    status_errors: int = 0
    stale_replies: int = 0  # packets dropped as the late answer to an earlier request (module docstring)

    def as_dict(self) -> dict:
        return dict(self.__dict__)


@dataclass
class CycleReading:
    """What one bulk read brought back. Missing devices are absent from `positions` / imu is None."""

    imu_block: bytes | None
    positions: dict[int, int] = field(default_factory=dict)  # servo id -> present position ticks
    errors: dict[int, int] = field(default_factory=dict)  # device id -> status error bits (non-zero)
    t_sent: float = 0.0
    t_done: float = 0.0


def open_serial(port: str, baud: int = 1_000_000, timeout: float = 0.0) -> serial.Serial:
    """Open the port raw (8N1, no flow control), non-blocking reads; LinkError names the port."""
    try:
        return serial.Serial(port, baudrate=baud, timeout=timeout, write_timeout=0.1, exclusive=True)
    except (serial.SerialException, OSError, ValueError) as exc:
        raise LinkError(f"cannot open serial port {port}: {exc}") from exc


class Cm730Driver:
    def __init__(
        self,
        transport,
        cm_map: reg.Cm730Map = reg.CUSTOM_CM730,
        servo_ids: Sequence[int] = reg.servo_ids(),
        timeout: float = 0.01,
        retries: int = 2,
        wire_baud: int | None = None,
    ) -> None:
        """`wire_baud`: the line's rate, for the late-answer check (None: a transport that answers at
        once, such as the in-process loopback; no check)."""
        self.port = transport
        self.map = cm_map
        self.servo_ids = tuple(servo_ids)
        self.timeout = timeout
        self.retries = retries
        self.parser = p1.StreamParser()
        self.stats = LinkStats()
        self.wire_baud = wire_baud
        self._t_sent = 0.0  # when the last request went out, and its length: the late-answer bound
        self._sent_len = 0
        self._after_miss = False  # the last transaction ended with a device silent: it may answer late
        self._bulk_request = p1.bulk_read(
            [(reg.CM730_ID, cm_map.block_start, cm_map.block_length)]
            + [(i, reg.MX_PRESENT_POSITION, 2) for i in self.servo_ids]
        )

    @classmethod
    def open(cls, port: str, baud: int = 1_000_000, **kwargs) -> "Cm730Driver":
        return cls(open_serial(port, baud), wire_baud=baud, **kwargs)

    @property
    def checksum_errors(self) -> int:
        return self.parser.checksum_errors

    def close(self) -> None:
        try:
            self.port.close()
        except Exception:  # noqa: BLE001 - closing a dead port must not raise
            pass

    # --- low level ------------------------------------------------------------------------------

    def _send(self, packet: bytes) -> None:
        try:
            self.port.reset_input_buffer()  # stale bytes of an earlier, timed-out answer
            self.parser.clear()
            self._t_sent = time.monotonic()  # before the write: the bound errs towards taking a packet
            self._sent_len = len(packet)
            self.port.write(packet)
        except Exception as exc:  # noqa: BLE001 - SerialException, OSError, termios.error: the port is gone
            raise LinkError(f"serial write failed: {exc}") from exc
        self.stats.packets_sent += 1
        self.stats.bytes_sent += len(packet)

    def _collect(self, ids: Sequence[int], timeout: float) -> dict[int, p1.Packet]:
        """Status packets from `ids`, in any order, until all are in or `timeout` passes."""
        want = set(ids)
        got: dict[int, p1.Packet] = {}
        deadline = time.monotonic() + timeout
        check_late = self._after_miss and bool(self.wire_baud)
        while want - got.keys():
            try:
                waiting = self.port.in_waiting
                data = self.port.read(max(1, waiting))
            except Exception as exc:  # noqa: BLE001 - whatever the port raises, it is gone
                raise LinkError(f"serial read failed: {exc}") from exc
            if data:
                arrived = time.monotonic()
                self.stats.bytes_received += len(data)
                for packet in self.parser.feed(data):
                    if packet.id not in want:
                        continue
                    if check_late and arrived < self._earliest_answer(packet):
                        self.stats.stale_replies += 1
                        continue
                    got[packet.id] = packet
                if arrived >= deadline:  # a line that never falls silent (noise, a flood) times out as well
                    break
                continue
            remaining = deadline - time.monotonic()
            if remaining <= 0:
                break
            self._wait_readable(min(remaining, 0.002))
        self._after_miss = bool(want - got.keys())
        return got

    def _earliest_answer(self, packet: p1.Packet) -> float:
        """The soonest a true answer to the last request can be complete: request and status on the wire."""
        wire_bytes = self._sent_len + len(packet.params) + 6  # FF FF ID LEN ERR params CHK
        return self._t_sent + wire_bytes * 10 / self.wire_baud

    def _wait_readable(self, seconds: float) -> None:
        fileno = getattr(self.port, "fileno", None)
        if fileno is None:
            time.sleep(min(seconds, 0.0001))
            return
        try:
            select.select([fileno()], [], [], seconds)
        except (OSError, ValueError) as exc:
            raise LinkError(f"serial port gone: {exc}") from exc

    def transact(self, packet: bytes, device_id: int) -> p1.Packet:
        """Send and wait for one device's status; retry on timeout; raise the status's ServoError."""
        for attempt in range(self.retries + 1):
            if attempt:
                self.stats.retries += 1
            self._send(packet)
            got = self._collect([device_id], self.timeout)
            if device_id in got:
                status = got[device_id]
                if status.error:
                    self.stats.status_errors += 1
                p1.raise_for_status(device_id, status.error)
                return status
            self.stats.timeouts += 1
        raise LinkTimeout(f"device {device_id}: no status after {self.retries + 1} tries "
                          f"({self.timeout * 1e3:.0f} ms each)")

    # --- instructions ---------------------------------------------------------------------------

    def ping(self, device_id: int) -> bool:
        try:
            self.transact(p1.ping(device_id), device_id)
            return True
        except LinkTimeout:
            return False

    def read(self, device_id: int, address: int, length: int) -> bytes:
        status = self.transact(p1.read(device_id, address, length), device_id)
        if len(status.params) != length:
            raise LinkTimeout(f"device {device_id}: read {length} bytes at {address}, got {len(status.params)}")
        return status.params

    def write(self, device_id: int, address: int, data: bytes | Sequence[int]) -> None:
        packet = p1.write(device_id, address, data)
        if device_id == p1.BROADCAST_ID:
            self._send(packet)
        else:
            self.transact(packet, device_id)

    def sync_write(self, address: int, length: int, data: dict[int, bytes | Sequence[int]]) -> None:
        self._send(p1.sync_write(address, length, data))

    def bulk_read(self, requests: Sequence[tuple[int, int, int]], timeout: float | None = None
                  ) -> dict[int, p1.Packet]:
        self._send(p1.bulk_read(requests))
        return self._collect([r[0] for r in requests], self.timeout if timeout is None else timeout)

    # --- the robot's cycle ----------------------------------------------------------------------

    def read_cycle(self) -> CycleReading:
        t0 = time.monotonic()
        self._send(self._bulk_request)
        got = self._collect((reg.CM730_ID,) + self.servo_ids, self.timeout)
        reading = CycleReading(imu_block=None, t_sent=t0)
        for device_id, status in got.items():
            if status.error:
                reading.errors[device_id] = status.error
                self.stats.status_errors += 1
            if device_id == reg.CM730_ID:
                if len(status.params) == self.map.block_length:
                    reading.imu_block = status.params
            elif len(status.params) == 2:
                ticks = status.params[0] | (status.params[1] << 8)
                if ticks < reg.TICKS_PER_REV:  # an MX in joint mode reads 0..4095: anything else is no position
                    reading.positions[device_id] = ticks
        if len(got) < 1 + len(self.servo_ids):
            self.stats.timeouts += 1
        reading.t_done = time.monotonic()
        return reading

    def write_cycle(self, goals: np.ndarray, p_gains: np.ndarray) -> None:
        """SYNC_WRITE at 28: [P, 0, goal lo, goal hi] per servo, in `servo_ids` order."""
        data = {
            sid: bytes((int(p), 0, int(g) & 0xFF, (int(g) >> 8) & 0xFF))
            for sid, g, p in zip(self.servo_ids, goals, p_gains)
        }
        self.sync_write(reg.MX_P_GAIN, 4, data)

    def set_torque(self, enabled: bool) -> None:
        self.sync_write(reg.MX_TORQUE_ENABLE, 1, {sid: bytes((int(enabled),)) for sid in self.servo_ids})

    def set_dxl_power(self, on: bool) -> None:
        self.write(reg.CM730_ID, self.map.dxl_power, bytes((int(on),)))

    @property
    def bytes_per_cycle(self) -> int:
        """Bytes on the wire for one cycle: bulk-read request + all replies + the sync write."""
        replies = (self.map.block_length + 6) + len(self.servo_ids) * (2 + 6)
        sync = 8 + 5 * len(self.servo_ids)  # FF FF ID LEN INST addr L, (id + 4 bytes) × n, CHK
        return len(self._bulk_request) + replies + sync
