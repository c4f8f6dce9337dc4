"""Without an operator (stdin closed, as under nohup or a service) nothing walks, and the command says why
instead of stopping silently or with an EOFError; `simreal trial --gui` without a display says so too."""
from __future__ import annotations

import os
import subprocess
import sys

import pytest

from simreal.broker.processes import endpoint, free_port, start_broker, stop

pytestmark = pytest.mark.slow

SIMREAL = [sys.executable, "-m", "simreal.cli"]


def test_the_robot_worker_without_an_operator_stops_and_says_why(tmp_path):
    port = free_port()
    broker = start_broker(port, str(tmp_path / "ledger.sqlite"), log_path=str(tmp_path / "broker.log"))
    tty = tmp_path / "tty"  # the worker waits for the port to exist, then for the operator
    tty.write_text("")
    try:
        out = subprocess.run([*SIMREAL, "worker", "robot", "--port", str(tty), "--connect", endpoint(port),
                              "--no-realtime"], stdin=subprocess.DEVNULL, capture_output=True, text=True,
                             timeout=120)
    finally:
        stop([broker])
    assert out.returncode == 0, out.stderr
    assert "stdin is closed" in out.stdout and "--no-confirm" in out.stdout, out.stdout
    assert "stopped after 0 trial(s)" in out.stdout
    assert "Traceback" not in out.stderr


def test_a_real_trial_without_an_operator_does_not_walk_and_says_why(tmp_path):
    tty = tmp_path / "tty"  # never opened: the confirmation comes first
    tty.write_text("")
    out = subprocess.run([*SIMREAL, "trial", "--fidelity", "real", "--port", str(tty)], stdin=subprocess.DEVNULL,
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 1
    assert "stdin is closed" in out.stderr and "did not move" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr and "EOFError" not in out.stderr


def test_a_sim_trial_with_gui_and_no_display_says_so():
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    out = subprocess.run([*SIMREAL, "trial", "--gui"], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 1
    assert "needs a display" in out.stderr and "Traceback" not in out.stderr, out.stderr
