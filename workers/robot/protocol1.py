"""Dynamixel protocol 1.0: packet framing, instruction builders, status decoding. Pure, no I/O.

Instruction packet  FF FF ID LEN INST P1..PN CHK,   LEN = N + 2,
status packet       FF FF ID LEN ERR  P1..PN CHK,
checksum            CHK = ~(ID + LEN + INST|ERR + Σ P) & 0xFF            (REFERENCE.md §7)

The status byte's bits are errors of the device that answers (0 input voltage, 1 angle limit,
2 overheating, 3 range, 4 checksum, 5 overload, 6 instruction); `raise_for_status` turns them into a
typed exception that names the servo. `StreamParser` frames packets out of a byte stream that may hold
garbage, truncated or corrupted packets: it skips bytes until a header with a valid checksum, so it
only ever yields frames whose checksum holds (the protocol's own 8-bit guarantee: no more, no less).
"""
from __future__ import annotations

from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass

HEADER = b"\xff\xff"
BROADCAST_ID = 0xFE
MAX_ID = 0xFD  # 0..253 are device IDs; 0xFE is broadcast; 0xFF cannot be an ID (it would be a header)
MAX_PACKET_LEN = 255  # LEN is one byte

PING = 0x01
READ = 0x02
WRITE = 0x03
REG_WRITE = 0x04
ACTION = 0x05
RESET = 0x06
SYNC_WRITE = 0x83
BULK_READ = 0x92
INSTRUCTIONS = {PING, READ, WRITE, REG_WRITE, ACTION, RESET, SYNC_WRITE, BULK_READ}

# Status error bits, bit index -> name.
ERROR_BITS: dict[int, str] = {
    0: "input voltage",
    1: "angle limit",
    2: "overheating",
    3: "range",
    4: "checksum",
    5: "overload",
    6: "instruction",
}


class ProtocolError(Exception):
    """A malformed packet or an argument the protocol cannot express."""


class ServoError(Exception):
    """A device answered with error bits set. `servo_id`: who; `error`: the raw status byte."""

    def __init__(self, servo_id: int, error: int) -> None:
        self.servo_id = servo_id
        self.error = error
        self.names = error_names(error)
        super().__init__(f"servo {servo_id}: {', '.join(self.names)} error (status 0x{error:02x})")


class InputVoltageError(ServoError):
    pass


class AngleLimitError(ServoError):
    pass


class OverheatingError(ServoError):
    pass


class RangeError(ServoError):
    pass


class ChecksumStatusError(ServoError):
    """The device received our packet with a bad checksum."""


class OverloadError(ServoError):
    pass


class InstructionError(ServoError):
    pass


# When several bits are set, the exception's type is that of the most serious one (hardware first).
_SEVERITY: tuple[tuple[int, type[ServoError]], ...] = (
    (5, OverloadError),
    (2, OverheatingError),
    (0, InputVoltageError),
    (6, InstructionError),
    (4, ChecksumStatusError),
    (3, RangeError),
    (1, AngleLimitError),
)


def error_names(error: int) -> list[str]:
    return [name for bit, name in ERROR_BITS.items() if error & (1 << bit)] or (["unknown"] if error else [])


def raise_for_status(servo_id: int, error: int) -> None:
    """Raise the typed `ServoError` for a status byte with any error bit set; return if it is 0."""
    if not error:
        return
    for bit, cls in _SEVERITY:
        if error & (1 << bit):
            raise cls(servo_id, error)
    raise ServoError(servo_id, error)  # bit 7 only: reserved, still an error


def checksum(body: bytes | bytearray) -> int:
    """CHK over ID, LEN, INST/ERR and the parameters (everything after the header, before CHK)."""
    return (~sum(body)) & 0xFF


@dataclass(frozen=True)
class Packet:
    """A framed packet. For instruction packets `code` is the instruction, for status packets the
    error byte; the wire format cannot tell the two apart, the direction of the link does."""

    id: int
    code: int
    params: bytes = b""

    def encode(self) -> bytes:
        return build_packet(self.id, self.code, self.params)

    @property
    def error(self) -> int:
        return self.code


def build_packet(device_id: int, code: int, params: bytes | Sequence[int] = b"") -> bytes:
    params = bytes(params)
    if not 0 <= device_id <= BROADCAST_ID:
        raise ProtocolError(f"device id {device_id} outside 0..{BROADCAST_ID}")
    if not 0 <= code <= 0xFF:
        raise ProtocolError(f"instruction/error byte {code} outside 0..255")
    length = len(params) + 2
    if length > MAX_PACKET_LEN:
        raise ProtocolError(f"packet too long: {len(params)} parameter bytes (at most {MAX_PACKET_LEN - 2})")
    body = bytes((device_id, length, code)) + params
    return HEADER + body + bytes((checksum(body),))


def parse_packet(data: bytes) -> Packet:
    """Parse exactly one complete packet; raise ProtocolError if it is not one."""
    if len(data) < 6 or data[:2] != HEADER:
        raise ProtocolError(f"not a packet: {data.hex(' ')}")
    device_id, length = data[2], data[3]
    if device_id == 0xFF or length < 2 or len(data) != length + 4:
        raise ProtocolError(f"bad id or length: {data.hex(' ')}")
    if checksum(data[2:-1]) != data[-1]:
        raise ProtocolError(f"checksum mismatch: {data.hex(' ')}")
    return Packet(device_id, data[4], bytes(data[5:-1]))


# --- instruction builders -------------------------------------------------------------------------

def ping(device_id: int) -> bytes:
    return build_packet(device_id, PING)


def read(device_id: int, address: int, length: int) -> bytes:
    _check_byte("address", address)
    if not 1 <= length <= 0xFF:
        raise ProtocolError(f"read length {length} outside 1..255")
    return build_packet(device_id, READ, (address, length))


def write(device_id: int, address: int, data: bytes | Sequence[int]) -> bytes:
    _check_byte("address", address)
    data = bytes(data)
    if not data:
        raise ProtocolError("WRITE needs at least one data byte")
    return build_packet(device_id, WRITE, bytes((address,)) + data)


def sync_write(address: int, length: int, data: Mapping[int, bytes | Sequence[int]]) -> bytes:
    """SYNC_WRITE to broadcast: [addr, L, (id, d1..dL) × n], LEN = (L + 1)·n + 4. No device answers."""
    _check_byte("address", address)
    if not 1 <= length <= 0xFF:
        raise ProtocolError(f"sync-write length {length} outside 1..255")
    params = bytearray((address, length))
    for device_id, values in data.items():
        values = bytes(values)
        if len(values) != length:
            raise ProtocolError(f"sync-write data for id {device_id} has {len(values)} bytes, not {length}")
        _check_id(device_id)
        params.append(device_id)
        params += values
    return build_packet(BROADCAST_ID, SYNC_WRITE, params)


def bulk_read(requests: Iterable[tuple[int, int, int]]) -> bytes:
    """BULK_READ to broadcast: [0x00, (L, id, addr) × n], LEN = 3n + 3, for requests (id, addr, L).

    Devices answer in request order, each after it has seen the previous one's status; an ID may appear
    only once.
    """
    params = bytearray((0x00,))
    seen: set[int] = set()
    for device_id, address, length in requests:
        _check_id(device_id)
        _check_byte("address", address)
        if not 1 <= length <= 0xFF:
            raise ProtocolError(f"bulk-read length {length} outside 1..255")
        if device_id in seen:
            raise ProtocolError(f"id {device_id} appears twice in one bulk read")
        seen.add(device_id)
        params += bytes((length, device_id, address))
    return build_packet(BROADCAST_ID, BULK_READ, params)


def parse_bulk_read(params: bytes) -> list[tuple[int, int, int]]:
    """The (id, addr, L) requests of a BULK_READ's parameters."""
    if len(params) < 1 or (len(params) - 1) % 3:
        raise ProtocolError(f"bad bulk-read parameters: {params.hex(' ')}")
    return [(params[i + 1], params[i + 2], params[i]) for i in range(1, len(params), 3)]


def parse_sync_write(params: bytes) -> tuple[int, dict[int, bytes]]:
    """(address, {id: data}) of a SYNC_WRITE's parameters."""
    if len(params) < 2:
        raise ProtocolError("sync-write without address and length")
    address, length = params[0], params[1]
    if length == 0 or (len(params) - 2) % (length + 1):
        raise ProtocolError(f"bad sync-write parameters: {params.hex(' ')}")
    step = length + 1
    return address, {params[i]: bytes(params[i + 1:i + step]) for i in range(2, len(params), step)}


def _check_id(device_id: int) -> None:
    if not 0 <= device_id <= MAX_ID:
        raise ProtocolError(f"device id {device_id} outside 0..{MAX_ID}")


def _check_byte(what: str, value: int) -> None:
    if not 0 <= value <= 0xFF:
        raise ProtocolError(f"{what} {value} outside 0..255")


# --- stream framing -------------------------------------------------------------------------------

class StreamParser:
    """Incremental framer: `feed(bytes)` returns the complete, checksum-valid packets found so far.

    Resynchronization: at a candidate header FF FF it needs ID ≠ FF and LEN ≥ 2, then LEN + 4 bytes;
    if the checksum fails it drops one byte and searches again, so a corrupted or truncated packet costs
    only itself. Counters: `checksum_errors` (frames rejected by checksum), `discarded` (bytes skipped).
    """

    def __init__(self, on_checksum_error: Callable[[int], None] | None = None) -> None:
        self._buf = bytearray()
        self.checksum_errors = 0
        self.discarded = 0
        self._on_checksum_error = on_checksum_error  # called with the frame's ID (a device answers it)

    def feed(self, data: bytes) -> list[Packet]:
        self._buf += data
        out: list[Packet] = []
        buf = self._buf
        while True:
            start = buf.find(HEADER)
            if start < 0:
                # keep a trailing FF: it may be the first half of the next header
                keep = 1 if buf.endswith(b"\xff") else 0
                self.discarded += len(buf) - keep
                del buf[:len(buf) - keep]
                break
            if start:
                self.discarded += start
                del buf[:start]
            if len(buf) < 4:
                break
            device_id, length = buf[2], buf[3]
            if device_id == 0xFF or length < 2:
                self.discarded += 1
                del buf[:1]
                continue
            end = length + 4
            if len(buf) < end:
                break
            if checksum(buf[2:end - 1]) != buf[end - 1]:
                self.checksum_errors += 1
                if self._on_checksum_error is not None:
                    self._on_checksum_error(device_id)
                self.discarded += 1
                del buf[:1]
                continue
            out.append(Packet(buf[2], buf[4], bytes(buf[5:end - 1])))
            del buf[:end]
        return out

    def pending(self) -> int:
        """Bytes held back waiting for the rest of a packet."""
        return len(self._buf)

    def clear(self) -> None:
        self.discarded += len(self._buf)
        self._buf.clear()
