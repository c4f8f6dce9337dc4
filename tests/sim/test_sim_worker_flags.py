"""`simreal worker sim` with a bad flag: a usage error (exit 2, no traceback), before it looks for a broker
(an endpoint nobody listens on here: a worker that went ahead would wait for it, and the timeout fail it)."""
from __future__ import annotations

import subprocess
import sys

import pytest

from simreal.broker.processes import free_port


@pytest.mark.parametrize("flags, says", [
    (["--log-level", "bogus"], "--log-level"),
    (["--max-trials", "0"], "--max-trials"),
])
def test_sim_worker_refuses_a_bad_flag_without_a_traceback(flags, says):
    done = subprocess.run([sys.executable, "-m", "simreal.cli", "worker", "sim", "--connect",
                           f"tcp/127.0.0.1:{free_port()}", *flags], capture_output=True, text=True, timeout=30)
    assert done.returncode == 2, done.stderr[-2000:]
    assert "Traceback" not in done.stderr and says in done.stderr, done.stderr[-2000:]


def test_sim_worker_takes_a_log_level_in_any_case():
    done = subprocess.run([sys.executable, "-m", "simreal.cli", "worker", "sim", "--log-level", "debug",
                           "--jobs", "0"], capture_output=True, text=True, timeout=30)
    assert done.returncode == 2 and "--jobs must be" in done.stderr, done.stderr[-2000:]
