"""A robot worker waiting for its serial port (the robot off) pulls nothing; it says why in its hellos, so
`simreal status` shows it seen and waiting, not `silent` (which reads as frozen), and the note goes once it pulls."""
from __future__ import annotations

import time

import pytest

from simreal.broker.client import Client
from simreal.broker.processes import endpoint, free_port, spawn, start_broker, stop, wait_workers
from simreal.broker.status_cli import format_status

pytestmark = pytest.mark.slow


def _robot(c: Client) -> dict:
    return next(w for w in c.status()["workers"] if w["fidelity"] == "real")


def test_status_shows_a_robot_worker_waiting_for_its_port_and_then_pulling(tmp_path):
    port, tty = free_port(), tmp_path / "ttyROBOT"
    procs = [start_broker(port, str(tmp_path / "ledger.sqlite"), "--lease", "1", log_path=str(tmp_path / "b.log"))]
    try:
        procs.append(spawn(["worker", "robot", "--port", str(tty), "--connect", endpoint(port), "--no-realtime",
                            "--no-confirm", "--name", "robot"], str(tmp_path / "robot.log")))
        with Client(endpoint(port), timeout=15.0) as c:
            wait_workers(c, 1, fidelity="real")
            time.sleep(2.5)  # more than two leases without a pull
            robot = _robot(c)
            assert robot["note"] == f"waiting for the robot on {tty}", robot
            assert robot["last_seen_s"] < 1.0, robot  # seen through its hellos
            lines = format_status(c.status()).splitlines()
            line = next(text for text in lines if text.split()[:2] == ["robot", "real"])
            assert " yes " in line and "silent" not in line and f"waiting for the robot on {tty}" in line, line
            tty.write_text("")  # the port is there: it pulls, and the note goes
            deadline = time.monotonic() + 10.0
            while _robot(c)["note"] is not None:
                assert time.monotonic() < deadline, (_robot(c), (tmp_path / "robot.log").read_text())
                time.sleep(0.1)
            assert _robot(c)["alive"]
    finally:
        stop(procs)
