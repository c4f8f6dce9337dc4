"""The robot worker pings the CM730 once at start and says what it found: a board that answers, a port with
nobody on it (a wrong port, the robot's power off), a port that cannot be opened, a port not there yet."""
from __future__ import annotations

import os

import pytest

from simreal.workers.robot.cli import board_check

pytestmark = pytest.mark.slow


def test_the_fake_robots_board_answers(fake_robot_factory):
    robot = fake_robot_factory()
    assert board_check(str(robot.link), 1_000_000) == f"the CM730 (ID 200) answers on {robot.link} at 1000000 baud"
    # the port is closed again: a trial can open it (pyserial's exclusive lock would refuse a second open)
    assert board_check(str(robot.link), 1_000_000).startswith("the CM730 (ID 200) answers")


def test_a_pseudo_terminal_nobody_answers_on_is_a_warning(tmp_path):
    master, slave = os.openpty()  # a real tty, silent: as a USB adapter of a robot switched off
    name = os.ttyname(slave)
    try:
        text = board_check(name, 1_000_000)
    finally:
        os.close(master)
        os.close(slave)
    assert text.startswith(f"warning: no CM730 (ID 200) answers on {name} at 1000000 baud"), text
    assert "power off?" in text and "each trial checks again" in text, text


def test_a_file_that_is_no_serial_port_and_a_missing_port(tmp_path):
    plain = tmp_path / "not-a-tty"
    plain.write_text("")
    text = board_check(str(plain), 1_000_000)
    assert text.startswith(f"warning: cannot open serial port {plain}") and text.endswith("each trial tries again")
    missing = tmp_path / "ttyUSB9"
    assert board_check(str(missing), 1_000_000) == (
        f"{missing} does not exist yet: the worker waits for it (robot off, or the fake robot not started)")
