"""Fixtures of the robot tests: a real `simreal fake-robot` process on a real pseudo-terminal."""
from __future__ import annotations

import os
import subprocess
import sys
import time
from pathlib import Path

import pytest


class FakeRobotProcess:
    def __init__(self, link: Path, *extra: str) -> None:
        self.link = link
        self.args = [sys.executable, "-m", "simreal.cli", "fake-robot", "--link", str(link), *extra]
        self.proc: subprocess.Popen | None = None

    def start(self, timeout: float = 30.0) -> "FakeRobotProcess":
        self.proc = subprocess.Popen(self.args, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        line = self.proc.stdout.readline()  # "fake robot ready: ..." once the link exists
        if "ready" not in line:
            self.proc.kill()
            raise RuntimeError(f"fake robot did not start: {line!r} {self.proc.stderr.read()}")
        deadline = time.monotonic() + timeout
        while not os.path.exists(self.link) and time.monotonic() < deadline:
            time.sleep(0.01)
        return self

    def kill(self) -> None:
        if self.proc and self.proc.poll() is None:
            self.proc.kill()
            self.proc.wait(10)

    def stop(self) -> str:
        if self.proc and self.proc.poll() is None:
            self.proc.terminate()
            try:
                out, _ = self.proc.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                out, _ = self.proc.communicate()
            return out
        return ""


@pytest.fixture
def fake_robot_factory(tmp_path):
    started: list[FakeRobotProcess] = []

    def make(*extra: str, name: str = "ttyFAKE") -> FakeRobotProcess:
        robot = FakeRobotProcess(tmp_path / name, *extra)
        started.append(robot)
        return robot.start()

    yield make
    for robot in started:
        robot.stop()
