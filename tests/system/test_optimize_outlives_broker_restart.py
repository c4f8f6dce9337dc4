"""`simreal optimize` against a broker that is SIGKILLed mid-study and started again on its ledger after
longer than the daemon's `--timeout`: the daemon waits for it and goes on from the ledger (it used to end
with "error: no reply from the broker to '...' within 5.0 s", leaving the study stopped overnight).

All processes on loopback (fresh interpreters, `simreal.broker.processes.spawn`), stopped by pid.
"""
from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from simreal.broker.client import Client
from simreal.broker.ledger import read_ledger
from simreal.broker.processes import endpoint, free_port, spawn, start_broker, start_function_worker, stop, wait_workers

pytestmark = pytest.mark.slow
TIMEOUT = 2.0  # the daemon's --timeout; the broker stays down three times as long


def _done(ledger: Path) -> int:
    try:
        return sum(t.state == "done" for t in read_ledger(str(ledger))[1])
    except (FileNotFoundError, OSError):
        return 0


def test_the_daemon_waits_for_a_restarted_broker_and_finishes_the_study(tmp_path: Path) -> None:
    port, ledger = free_port(), tmp_path / "ledger.sqlite"
    procs: list[subprocess.Popen] = []
    try:
        broker = start_broker(port, str(ledger), log_path=str(tmp_path / "broker.log"))
        procs.append(broker)
        for i in range(2):
            procs.append(start_function_worker(port, "--fidelity", "sim", "--delay", "0.3", "--name", f"sim-{i}",
                                               log_path=str(tmp_path / f"sim-{i}.log")))
        procs.append(start_function_worker(port, "--fidelity", "real", "--delay", "1.0", "--name", "robot",
                                           log_path=str(tmp_path / "robot.log")))
        with Client(endpoint(port), timeout=20.0) as client:
            wait_workers(client, 3)
        log = tmp_path / "daemon.log"
        daemon = spawn(["optimize", "forrester", "--connect", endpoint(port), "--out", str(tmp_path / "out"),
                        "--timeout", str(TIMEOUT)], log_path=str(log))
        procs.append(daemon)
        deadline = time.monotonic() + 120
        while _done(ledger) < 8:
            assert daemon.poll() is None, log.read_text()[-3000:]
            assert time.monotonic() < deadline, "the daemon made no progress"
            time.sleep(0.1)
        os.kill(broker.pid, signal.SIGKILL)
        broker.wait()
        time.sleep(3 * TIMEOUT)
        assert daemon.poll() is None, "the daemon ended while the broker was gone:\n" + log.read_text()[-3000:]
        procs.append(start_broker(port, str(ledger), log_path=str(tmp_path / "broker-2.log")))
        try:
            code = daemon.wait(240)
        except subprocess.TimeoutExpired:
            pytest.fail("the daemon did not finish after the broker came back:\n" + log.read_text()[-3000:])
        assert code == 0, log.read_text()[-3000:]
        assert "waiting for it" in log.read_text()
        result = json.loads((tmp_path / "out" / "result.json").read_text())
        assert result["stopped_by"] in ("entropy", "max_iterations"), result
        trials = read_ledger(str(ledger))[1]
        done = [t for t in trials if t.state == "done"]
        assert result["iterations"] == len(done)  # every result told, none twice
        assert not [t for t in trials if t.state in ("queued", "running")]
        ids = [t.trial_id for t in trials]
        assert len(ids) == len(set(ids))
    finally:
        stop(procs)
