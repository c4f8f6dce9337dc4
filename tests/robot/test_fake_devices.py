"""The emulated bus in-process: bulk-read chains, REG_WRITE/ACTION, power-on reset, the gap file."""
from __future__ import annotations

import pytest

from simreal.workers.robot import protocol1 as p1
from simreal.workers.robot import registers as reg
from simreal.workers.robot.emulated import build_robot
from simreal.workers.robot.fake_devices import robot_bus
from simreal.workers.robot.gap import DEFAULT_GAP, load_gap


def _statuses(bus, packet: bytes) -> list[p1.Packet]:
    parser = p1.StreamParser()
    return [pk for _, reply in bus.handle(packet) for pk in parser.feed(reply)]


def test_bulk_read_replies_in_request_order():
    bus = robot_bus()
    replies = _statuses(bus, p1.bulk_read([(14, 36, 2), (200, 24, 27), (3, 30, 2)]))
    assert [r.id for r in replies] == [14, 200, 3]
    assert [len(r.params) for r in replies] == [2, 27, 2]


def test_bulk_read_chain_stops_at_a_missing_device():
    """Each device answers after the previous one's status: a silent ID ends the chain."""
    bus = robot_bus()
    replies = _statuses(bus, p1.bulk_read([(1, 36, 2), (42, 36, 2), (2, 36, 2)]))
    assert [r.id for r in replies] == [1]


def test_reg_write_waits_for_action():
    bus = robot_bus()
    assert _statuses(bus, p1.build_packet(4, p1.REG_WRITE, [reg.MX_LED, 1]))[0].error == 0
    assert bus.servo(4).table[reg.MX_LED] == 0
    assert _statuses(bus, p1.build_packet(p1.BROADCAST_ID, p1.ACTION)) == []  # broadcast: silent
    assert bus.servo(4).table[reg.MX_LED] == 1
    assert _statuses(bus, p1.build_packet(4, p1.ACTION))[0].error & 0x40  # nothing registered


def test_a_renumbered_servo_answers_under_its_new_id():
    bus = robot_bus()
    # the status already carries the new ID (the e-manual's example: ID 1 → 0, status FF FF 00 02 00 FD)
    assert _statuses(bus, p1.write(5, reg.MX_ID, [50]))[0].id == 50
    assert _statuses(bus, p1.ping(5)) == []
    assert _statuses(bus, p1.ping(50))[0].id == 50
    assert bus.servo(5).id == 50  # the physics side still knows it as joint 5's servo


def test_overload_alarm_is_reported_in_every_status():
    bus = robot_bus()
    bus.servo(13).alarm = 0x20
    with pytest.raises(p1.OverloadError, match="servo 13"):
        status = _statuses(bus, p1.ping(13))[0]
        p1.raise_for_status(status.id, status.error)


def test_power_write_resets_the_world_and_holds_until_torque():
    robot = build_robot("simple")
    robot.bus.servo(1).table[reg.MX_TORQUE_ENABLE] = 1
    robot.bus.servo(1).set_u16(reg.MX_GOAL_POSITION, 2500)
    for _ in range(20):
        robot.tick()
    assert robot.bus.servo(1).u16(reg.MX_PRESENT_POSITION) != 2048
    resets = robot.resets
    robot.bus.handle(p1.write(reg.CM730_ID, reg.CUSTOM_CM730.dxl_power, [1]))
    assert _statuses(robot.bus, p1.ping(1)) == []  # booting servos are silent until the reset is done
    assert _statuses(robot.bus, p1.ping(reg.CM730_ID))  # the board itself answers
    robot.tick()
    assert _statuses(robot.bus, p1.ping(1))
    assert robot.resets == resets + 1
    assert robot.held and not robot.bus.servo(1).torque_enabled  # power-on: torque off
    assert robot.bus.servo(1).u16(reg.MX_PRESENT_POSITION) == 2048
    ticks = robot.ticks
    robot.tick()
    assert robot.ticks == ticks  # held: no physics until a servo takes the load


def test_gap_toml(tmp_path):
    f = tmp_path / "gap.toml"
    f.write_text("[gap]\ntrunk_mass_scale = 1.2\ntrunk_com_offset = [0.02, 0, 0]\ncommand_latency_cycles = 2\n")
    gap = load_gap(f)
    assert gap.trunk_mass_scale == 1.2 and gap.trunk_com_offset == (0.02, 0.0, 0.0)
    assert gap.command_latency_cycles == 2 and gap.foot_friction == DEFAULT_GAP.foot_friction
    f.write_text("trunk_mass = 1.2\n")
    with pytest.raises(ValueError, match="unknown key.*trunk_mass"):
        load_gap(f)
    f.write_text("command_latency_cycles = 1.5\n")
    with pytest.raises(ValueError, match="command_latency_cycles.*wrong type"):
        load_gap(f)
    f.write_text("servo_gain_scale = -1\n")
    with pytest.raises(ValueError, match="servo_gain_scale must be > 0"):
        load_gap(f)
    f.write_text("this is not toml")
    with pytest.raises(ValueError, match="not valid TOML"):
        load_gap(f)
    assert load_gap(None) is DEFAULT_GAP


def test_fake_robot_cli_rejects_a_bad_gap_file(tmp_path):
    import subprocess
    import sys

    bad = tmp_path / "gap.toml"
    bad.write_text("foot_fricton = 0.5\n")
    out = subprocess.run([sys.executable, "-m", "simreal.cli", "fake-robot", "--link", str(tmp_path / "tty"),
                          "--gap", str(bad)], capture_output=True, text=True, timeout=60)
    assert out.returncode == 2
    assert "foot_fricton" in out.stderr and "gap.toml" in out.stderr
    assert not (tmp_path / "tty").exists()


def test_fake_robot_removes_its_link_on_a_clean_stop(fake_robot_factory):
    import os

    fake = fake_robot_factory("--backend", "simple")
    assert os.path.islink(fake.link) and os.readlink(fake.link).startswith("/dev/pts/")
    out = fake.stop()
    assert "fake robot stopped" in out
    assert not os.path.lexists(fake.link)


from hypothesis import given, settings  # noqa: E402
from hypothesis import strategies as st  # noqa: E402


@settings(max_examples=200, deadline=None)
@given(st.lists(st.one_of(st.binary(max_size=40),
                          st.builds(lambda i, c, p: p1.build_packet(i, c, p), st.sampled_from([1, 2, 200, 254, 9]),
                                    st.sampled_from([1, 2, 3, 4, 5, 6, 0x83, 0x92, 0x55]),
                                    st.binary(max_size=12))), max_size=8))
def test_the_bus_survives_any_input_and_answers_only_well_formed_statuses(chunks):
    bus = robot_bus()
    for chunk in chunks:
        for delay, reply in bus.handle(chunk):
            assert delay >= 0
            status = p1.parse_packet(reply)  # a complete, checksum-valid packet
            assert status.id in bus.devices  # by current ID: a WRITE to address 3 may renumber
    assert all(0 <= bus.servo(i).u16(reg.MX_GOAL_POSITION) <= 4095 for i in range(1, 21))
