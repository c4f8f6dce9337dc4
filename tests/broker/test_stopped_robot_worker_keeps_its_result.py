"""A real trial walked to its end while the broker is gone, and the robot worker stopped (Ctrl-C) before the
broker is back: the worker keeps re-delivering the walk's result for a while, so the restarted broker records
the trial `done` with its cost. It used to give the result up at the first unanswered try after the stop, and
the ledger then called the walked trial `interrupted` (lease expired): an operator's retry walks it again.

Real processes on loopback: a broker, a real-fidelity function worker standing in for the robot worker (the
same `serve` loop), stopped by pid.
"""
from __future__ import annotations

import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from simreal.broker.client import Client
from simreal.broker.ledger import read_ledger
from simreal.broker.processes import endpoint, free_port, start_broker, start_function_worker, stop, wait_workers

pytestmark = pytest.mark.slow
STUDY = {"bounds": {"x1": [0.0, 1.0]}, "task": {"function": "forrester"}}
DELAY = 2.0  # the "walk"


def test_a_walked_result_survives_a_stop_while_the_broker_is_gone(tmp_path: Path) -> None:
    port, ledger = free_port(), str(tmp_path / "ledger.sqlite")
    broker = start_broker(port, ledger, log_path=str(tmp_path / "broker.log"))
    worker = start_function_worker(port, "--fidelity", "real", "--delay", str(DELAY), "--name", "robot",
                                   log_path=str(tmp_path / "worker.log"))
    procs: list[subprocess.Popen] = [broker, worker]
    try:
        with Client(endpoint(port), timeout=20.0) as client:
            wait_workers(client, 1)
            client.create_study("walks", STUDY)
            trial_id = client.submit("walks", "real", {"x1": 0.5})
            deadline = time.monotonic() + 20
            while client.get(trial_id).state != "running":
                assert time.monotonic() < deadline, "the trial was never leased"
                time.sleep(0.05)
        os.kill(broker.pid, signal.SIGKILL)  # mid-walk
        broker.wait()
        time.sleep(DELAY + 2.0)  # the walk is over; its result waits for a broker
        os.kill(worker.pid, signal.SIGINT)  # the operator stops the robot worker
        time.sleep(3.0)
        assert worker.poll() is None, "the worker gave its walked result up:\n" + \
            (tmp_path / "worker.log").read_text()[-2000:]
        procs.append(start_broker(port, ledger, log_path=str(tmp_path / "broker-2.log")))
        assert worker.wait(30) == 0
        (trial,) = read_ledger(ledger)[1]
        assert trial.state == "done", (trial.state, trial.reasons)
        assert trial.cost is not None and len(trial.attempts) == 1
    finally:
        stop(procs)
