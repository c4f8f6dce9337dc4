"""`simreal fake-robot --link PATH` takes PATH only when it is free or a stale link of a fake robot: a second
fake robot on one PATH took the link from the first (still running) and removed it on exit; a regular file
at PATH was replaced. Real `simreal fake-robot` processes on real pseudo-terminals."""
from __future__ import annotations

import os
import signal
import subprocess
import sys
from pathlib import Path

from simreal.workers.robot.driver import Cm730Driver

FAKE = [sys.executable, "-m", "simreal.cli", "fake-robot", "--backend", "simple", "--no-realtime"]


def _fake(link: Path, *extra: str) -> subprocess.CompletedProcess:
    return subprocess.run([*FAKE, "--link", str(link), "--duration", "1", *extra], capture_output=True,
                          text=True, timeout=60)


def _answers(link: Path) -> bool:
    driver = Cm730Driver.open(str(link), timeout=0.05, retries=5)
    try:
        return driver.read(13, 24, 1) in (b"\x00", b"\x01")  # a servo's torque-enable register
    finally:
        driver.close()


def test_a_second_fake_robot_on_the_same_link_is_refused_and_the_first_keeps_it(fake_robot_factory):
    first = fake_robot_factory("--backend", "simple", "--no-realtime")
    target = os.readlink(first.link)
    out = _fake(first.link)
    assert out.returncode != 0, out
    assert f"in use by another fake robot (pid {first.proc.pid})" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr
    assert os.readlink(first.link) == target  # not taken over, not removed on the second's exit
    assert _answers(first.link)
    first.stop()
    assert not os.path.lexists(first.link)  # the first removes its own link


def test_a_file_or_a_foreign_symlink_at_the_link_is_refused_and_left_as_it_was(tmp_path):
    regular = tmp_path / "notes"
    regular.write_text("keep me")
    out = _fake(regular)
    assert out.returncode != 0 and "exists and is not a symlink" in out.stderr, out.stderr
    assert regular.read_text() == "keep me"
    foreign = tmp_path / "serial-by-id"  # as udev's /dev/serial/by-id/... to a real adapter
    foreign.symlink_to(regular)
    out = _fake(foreign)
    assert out.returncode != 0 and "not a fake robot's pty" in out.stderr, out.stderr
    assert os.readlink(foreign) == str(regular)


def test_a_link_in_a_missing_folder_names_the_folder(tmp_path):
    out = _fake(tmp_path / "nonexistent_dir" / "tty")
    assert out.returncode != 0
    last = out.stderr.strip().splitlines()[-1]
    assert f"the folder {tmp_path / 'nonexistent_dir'} does not exist" in last, out.stderr
    assert ".tmp" not in out.stderr and "/dev/pts" not in out.stderr, out.stderr  # no internal temp file


def test_the_stale_link_of_a_killed_fake_robot_is_taken_over(fake_robot_factory, tmp_path):
    link = tmp_path / "ttyFAKE"  # the factory's default name
    link.symlink_to("/dev/pts/999999")  # dangling: a fake robot's pty, long gone
    first = fake_robot_factory("--backend", "simple", "--no-realtime")
    os.kill(first.proc.pid, signal.SIGKILL)  # no clean-up: the link and PATH.lock stay behind
    first.proc.wait(10)
    assert os.path.lexists(link)
    fake_robot_factory("--backend", "simple", "--no-realtime")  # the lock died with its holder
    assert _answers(link)


def test_on_exit_a_fake_robot_leaves_a_link_that_no_longer_points_to_its_pty(fake_robot_factory, tmp_path):
    fake = fake_robot_factory("--backend", "simple", "--no-realtime")
    other = tmp_path / "other"
    other.symlink_to("/dev/pts/999998")
    os.replace(other, fake.link)  # someone pointed PATH elsewhere meanwhile
    fake.stop()
    assert os.readlink(fake.link) == "/dev/pts/999998"
