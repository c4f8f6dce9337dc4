"""`simreal run --port P` while another broker already holds P (a `simreal broker` of the several-machines
setup, or another `simreal run`): the run's own broker cannot listen there, and the run must stop at that,
saying so, before any of its workers or its optimizer talk to the other broker — whose ledger gets none of
this run's study or trials (and whose trials none of this run's workers take)."""
from __future__ import annotations

import subprocess
import sys
import time

import pytest

from simreal.broker.client import Client
from simreal.broker.ledger import read_ledger
from simreal.broker.processes import endpoint, free_port, start_broker, stop

pytestmark = pytest.mark.slow


def test_a_run_on_a_port_another_broker_holds_stops_and_leaves_that_broker_alone(tmp_path):
    port = free_port()
    other_ledger = tmp_path / "other.sqlite"
    other = start_broker(port, str(other_ledger), log_path=str(tmp_path / "other-broker.log"))
    try:
        with Client(endpoint(port), timeout=30.0) as client:  # the other broker answers
            client.status()
        out = tmp_path / "run"
        run = subprocess.run([sys.executable, "-m", "simreal.cli", "run", "forrester", "--out", str(out),
                              "--port", str(port), "-k", "1", "--no-display", "--no-report",
                              "--function-delay", "0.02", "0.05", "--set", "termination.max_iterations=8",
                              "--set", "termination.min_iterations=4"],
                             capture_output=True, text=True, timeout=240)
        time.sleep(0.5)  # anything the run's processes sent has arrived
        studies, trials = read_ledger(str(other_ledger))
        assert other.poll() is None, "the other broker died"
    finally:
        stop([other])
    assert run.returncode != 0, run.stdout[-2000:]
    assert "forrester" not in studies and not trials, (studies, trials, run.stdout[-2000:])
    assert not (out / "result.json").exists()
    lines = run.stderr.strip().splitlines()
    assert lines and lines[-1].startswith("error: ") and "in use" in lines[-1], run.stderr
