"""Emulated Dynamixel protocol-1.0 devices: the CM730 (ID 200) and 20 MX servos on one bus.

Per the ROBOTIS protocol 1.0 e-manual:
- a device answers only packets addressed to its ID; broadcast (0xFE) gets no status, except BULK_READ,
  where the listed devices answer in request order, each after the previous one's status;
- status = FF FF ID LEN ERR P.. CHK, with ERR's bits: 0 input voltage, 1 angle limit, 2 overheating,
  3 range (a value out of range, or a write to a read-only cell), 4 checksum (the device got our packet
  with a bad checksum), 5 overload, 6 instruction (an unknown instruction, or ACTION without REG_WRITE);
- status return level (address 16): 0 = answer PING only, 1 = also READ (and BULK_READ), 2 = all;
- return delay (address 5): the device waits 2 µs × value before its status.

`FakeBus.handle(data)` takes the bytes the host sent and returns the replies as (delay_s, bytes) pairs,
the delay counted from the end of the previous reply (or of the request). The physics side reads goal
positions and gains from, and writes present values into, the devices' control tables.
"""
from __future__ import annotations

import threading
from collections.abc import Callable

from simreal.workers.gait.joints import JOINTS
from simreal.workers.robot import protocol1 as p1
from simreal.workers.robot import registers as reg

ERR_VOLTAGE, ERR_ANGLE, ERR_HEAT, ERR_RANGE, ERR_CHECKSUM, ERR_OVERLOAD, ERR_INSTRUCTION = (
    1 << b for b in range(7)
)

WriteHook = Callable[["Device", int, bytes], None]


class Device:
    """One device's control table and its protocol behaviour."""

    read_only: frozenset[int] = frozenset({0, 1, 2})

    def __init__(self, device_id: int, table: bytearray) -> None:
        self.table = table
        self.table[reg.MX_ID] = device_id
        self.alarm = 0  # persistent error bits (e.g. overload), reported in every status
        self.registered: tuple[int, bytes] | None = None
        self.on_write: WriteHook | None = None
        self.powered = True  # an unpowered (or still booting) device hears nothing and says nothing

    @property
    def id(self) -> int:
        return self.table[reg.MX_ID]

    @property
    def return_delay_s(self) -> float:
        return self.table[reg.MX_RETURN_DELAY] * 2e-6

    @property
    def status_level(self) -> int:
        return self.table[reg.MX_STATUS_RETURN_LEVEL]

    def u16(self, address: int) -> int:
        return self.table[address] | (self.table[address + 1] << 8)

    def set_u16(self, address: int, value: int) -> None:
        self.table[address] = value & 0xFF
        self.table[address + 1] = (value >> 8) & 0xFF

    # --- instructions ---------------------------------------------------------------------------

    def execute(self, packet: p1.Packet) -> tuple[int, bytes]:
        """Run one instruction addressed to this device (or broadcast); return (error bits, data)."""
        inst, params = packet.code, packet.params
        if inst == p1.PING:
            return 0, b""
        if inst == p1.READ:
            if len(params) != 2:
                return ERR_INSTRUCTION, b""
            address, length = params
            if address + length > len(self.table):
                return ERR_RANGE, b""
            return 0, bytes(self.table[address:address + length])
        if inst == p1.WRITE:
            if len(params) < 2:
                return ERR_INSTRUCTION, b""
            return self.write(params[0], params[1:]), b""
        if inst == p1.REG_WRITE:
            if len(params) < 2:
                return ERR_INSTRUCTION, b""
            self.registered = (params[0], bytes(params[1:]))
            self.table[44] = 1
            return 0, b""
        if inst == p1.ACTION:
            if self.registered is None:
                return ERR_INSTRUCTION, b""
            address, data = self.registered
            self.registered = None
            self.table[44] = 0
            return self.write(address, data), b""
        if inst == p1.RESET:
            self.reset_table()
            return 0, b""
        return ERR_INSTRUCTION, b""

    def write(self, address: int, data: bytes) -> int:
        """Write `data` at `address` if every cell is writable and every value in range."""
        if address + len(data) > len(self.table):
            return ERR_RANGE
        if any(a in self.read_only for a in range(address, address + len(data))):
            return ERR_RANGE
        staged = bytearray(self.table)
        staged[address:address + len(data)] = data
        if not self.valid(staged):
            return ERR_RANGE
        self.table[:] = staged
        if self.on_write is not None:
            self.on_write(self, address, bytes(data))
        return 0

    def valid(self, table: bytearray) -> bool:
        return table[reg.MX_ID] <= p1.MAX_ID

    def reset_table(self) -> None:
        """Factory reset keeps the ID (the bus would lose the device otherwise)."""


class MxServo(Device):
    """An MX-64/MX-106 in protocol 1.0 (control table 0..73)."""

    read_only = frozenset({0, 1, 2} | set(range(36, 47)))

    def __init__(self, device_id: int, model: str, return_delay: int = 0) -> None:
        self.model = model
        self.factory_return_delay = return_delay
        super().__init__(device_id, self._defaults(device_id))

    def _defaults(self, device_id: int) -> bytearray:
        t = bytearray(reg.MX_TABLE_SIZE)
        t[0], t[1] = reg.MODEL_NUMBERS[self.model] & 0xFF, reg.MODEL_NUMBERS[self.model] >> 8
        t[2] = 36  # firmware version
        t[reg.MX_ID] = device_id
        t[reg.MX_BAUD_RATE] = 1  # 1 Mbps
        t[reg.MX_RETURN_DELAY] = self.factory_return_delay
        t[8], t[9] = 0xFF, 0x0F  # CCW angle limit 4095 (CW limit 0): joint mode
        t[11] = 80  # temperature limit
        t[12], t[13] = 60, 160  # voltage limits (0.1 V)
        t[14], t[15] = 0xFF, 0x03  # max torque 1023
        t[reg.MX_STATUS_RETURN_LEVEL] = 2
        t[17], t[18] = 36, 36  # alarm LED / shutdown: overheating, overload
        t[22] = 1  # resolution divider
        t[reg.MX_P_GAIN] = reg.MX_DEFAULT_P_GAIN
        t[reg.MX_GOAL_POSITION], t[reg.MX_GOAL_POSITION + 1] = 0x00, 0x08
        t[reg.MX_TORQUE_LIMIT], t[reg.MX_TORQUE_LIMIT + 1] = 0xFF, 0x03
        t[reg.MX_PRESENT_POSITION], t[reg.MX_PRESENT_POSITION + 1] = 0x00, 0x08
        t[reg.MX_PRESENT_VOLTAGE] = 120
        t[reg.MX_PRESENT_TEMPERATURE] = 35
        t[48], t[49] = 32, 0  # punch
        return t

    def valid(self, t: bytearray) -> bool:
        u16 = lambda a: t[a] | (t[a + 1] << 8)  # noqa: E731
        return (
            super().valid(t)
            and t[reg.MX_TORQUE_ENABLE] <= 1
            and t[reg.MX_P_GAIN] <= 254
            and u16(reg.MX_GOAL_POSITION) <= 4095
            and u16(reg.MX_MOVING_SPEED) <= 2047
            and u16(reg.MX_TORQUE_LIMIT) <= 1023
            and u16(6) <= 4095
            and u16(8) <= 4095
        )

    def reset_table(self) -> None:
        self.table[:] = self._defaults(self.id)

    @property
    def torque_enabled(self) -> bool:
        return bool(self.table[reg.MX_TORQUE_ENABLE])

    @property
    def goal(self) -> int:
        return self.u16(reg.MX_GOAL_POSITION)

    @property
    def p_gain(self) -> int:
        return self.table[reg.MX_P_GAIN]

    def set_present(self, ticks: int, speed: int = 0, load: int = 0) -> None:
        self.set_u16(reg.MX_PRESENT_POSITION, max(0, min(4095, int(ticks))))
        self.set_u16(reg.MX_PRESENT_SPEED, speed)
        self.set_u16(reg.MX_PRESENT_LOAD, load)
        self.table[46] = int(self.goal != self.u16(reg.MX_PRESENT_POSITION))


class Cm730(Device):
    """The CM730 sub-controller: Dynamixel power switch, LEDs, button, battery, IMU registers."""

    def __init__(self, cm_map: reg.Cm730Map = reg.CUSTOM_CM730, return_delay: int = 0) -> None:
        self.map = cm_map
        self.factory_return_delay = return_delay
        sensors = set(range(cm_map.block_start + 6, cm_map.block_start + cm_map.block_length))
        self.read_only = frozenset({0, 1, 2} | sensors)
        super().__init__(reg.CM730_ID, self._defaults())

    def _defaults(self) -> bytearray:
        t = bytearray(self.map.table_size)
        model = reg.MODEL_NUMBERS["CM730"]
        t[0], t[1], t[2] = model & 0xFF, model >> 8, 0x81
        t[reg.MX_ID] = reg.CM730_ID
        t[reg.MX_BAUD_RATE] = 1
        t[reg.MX_RETURN_DELAY] = self.factory_return_delay
        t[reg.MX_STATUS_RETURN_LEVEL] = 2
        t[31] = 120  # battery 12.0 V
        self.write_imu_counts(t, [0, 0, 0], self.map.acc_to_counts([0.0, 0.0, 9.81]))
        return t

    def write_imu_counts(self, table: bytearray, gyro: list[int], acc: list[int]) -> None:
        for address, counts in zip(self.map.gyro + self.map.acc, list(gyro) + list(acc)):
            table[address:address + 2] = self.map.encode(counts)

    def set_imu(self, gyro: list[int], acc: list[int]) -> None:
        self.write_imu_counts(self.table, gyro, acc)

    def valid(self, t: bytearray) -> bool:
        return super().valid(t) and t[self.map.dxl_power] <= 1

    def reset_table(self) -> None:
        self.table[:] = self._defaults()

    @property
    def dxl_power(self) -> bool:
        return bool(self.table[self.map.dxl_power])


class FakeBus:
    """A multi-drop bus of devices: frames what the host sends and answers as the devices would.

    Thread safety: `lock` guards every control table; the physics thread takes it too.
    """

    def __init__(self, devices: list[Device]) -> None:
        self._by_start_id = {d.id: d for d in devices}  # the physics side's handle on each device
        self.lock = threading.RLock()
        self.parser = p1.StreamParser(on_checksum_error=self._checksum_error)
        self._bad: list[int] = []
        self.requests = 0
        self.goal_writes = 0  # SYNC_WRITEs that set goal positions

    def handle(self, data: bytes) -> list[tuple[float, bytes]]:
        replies: list[tuple[float, bytes]] = []
        with self.lock:
            packets = self.parser.feed(data)
            for bad_id in self._bad:  # a bad-checksum packet to one device: it says so (if it talks)
                device = self.devices.get(bad_id)
                if device is not None and device.status_level >= 2:
                    replies.append(self._status(device, ERR_CHECKSUM, b""))
            self._bad.clear()
            for packet in packets:
                self.requests += 1
                replies += self._dispatch(packet)
        return replies

    @property
    def devices(self) -> dict[int, Device]:
        """Powered devices by their *current* ID (a WRITE to address 3 renumbers a device, as on the
        real bus)."""
        return {d.id: d for d in self._by_start_id.values() if d.powered}

    def _checksum_error(self, device_id: int) -> None:
        self._bad.append(device_id)

    def _dispatch(self, packet: p1.Packet) -> list[tuple[float, bytes]]:
        devices = self.devices
        if packet.id == p1.BROADCAST_ID:
            if packet.code == p1.SYNC_WRITE:
                try:
                    address, data = p1.parse_sync_write(packet.params)
                except p1.ProtocolError:
                    return []
                for device_id, values in data.items():
                    if device_id in devices:
                        devices[device_id].write(address, values)
                if data and address <= reg.MX_GOAL_POSITION < address + len(next(iter(data.values()))):
                    self.goal_writes += 1  # the host's command of this cycle (what the server ticks on)
                return []
            if packet.code == p1.BULK_READ:
                return self._bulk_read(packet)
            for device in devices.values():  # broadcast WRITE, ACTION, ...: executed, never answered
                device.execute(packet)
            return []
        device = devices.get(packet.id)
        if device is None:
            return []
        error, data = device.execute(packet)
        level = device.status_level
        if packet.code == p1.PING or level >= 2 or (level == 1 and packet.code == p1.READ):
            return [self._status(device, error, data)]
        return []

    def _bulk_read(self, packet: p1.Packet) -> list[tuple[float, bytes]]:
        try:
            requests = p1.parse_bulk_read(packet.params)
        except p1.ProtocolError:
            return []
        replies = []
        devices = self.devices
        for device_id, address, length in requests:
            device = devices.get(device_id)
            if device is None:
                break  # the next device waits for this one's status, which never comes
            if device.status_level < 1:
                break
            error, data = device.execute(p1.Packet(device_id, p1.READ, bytes((address, length))))
            replies.append(self._status(device, error, data))
        return replies

    @staticmethod
    def _status(device: Device, error: int, data: bytes) -> tuple[float, bytes]:
        return device.return_delay_s, p1.build_packet(device.id, error | device.alarm, data)

    @property
    def cm730(self) -> Cm730:
        return self._by_start_id[reg.CM730_ID]  # type: ignore[return-value]

    def servo(self, servo_id: int) -> MxServo:
        """The servo that had `servo_id` when the bus was built (the joint it drives)."""
        return self._by_start_id[servo_id]  # type: ignore[return-value]


def robot_bus(cm_map: reg.Cm730Map = reg.CUSTOM_CM730, return_delay: int = 0) -> FakeBus:
    """The robot's bus: CM730 (ID 200) and the 20 servos of `joints.JOINTS`.

    return_delay: the value of every device's address 5; the robot's devices are configured to 0
    (the factory value is 250, i.e. 0.5 ms, too slow for a 21-device bulk read at 100 Hz).
    """
    devices: list[Device] = [Cm730(cm_map, return_delay)]
    devices += [MxServo(j.servo_id, j.servo, return_delay) for j in JOINTS]
    return FakeBus(devices)
