"""`simreal worker sim` against a running broker (real processes, real Zenoh on loopback)."""
from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from simreal.broker.client import Client
from simreal.broker.processes import endpoint, free_port, spawn, start_broker, stop, wait_workers

pytestmark = pytest.mark.slow

TASK = {"scenario": "ankle2d", "sequence": {"on_spot_s": 0.5, "forward_s": 1.0}}
GOOD = {"bounds": {"ankle_tilt.p": [0.0, 1.0], "ankle_tilt.d": [0.0, 0.2]}, "task": TASK}
WRONG_NAME = {"bounds": {"ankle_tilt.p": [0.0, 1.0], "ankle_tilt.q": [0.0, 0.2]}, "task": TASK}
NO_SCENARIO = {"bounds": {"ankle_tilt.p": [0.0, 1.0], "ankle_tilt.d": [0.0, 0.2]}, "task": {}}
FORRESTER = {"bounds": {"x1": [0.0, 1.0]}, "task": {"kind": "function", "function": "forrester"}}


@pytest.fixture
def broker(tmp_path: Path):
    port = free_port()
    procs = [start_broker(port, str(tmp_path / "ledger.sqlite"), log_path=str(tmp_path / "broker.log"))]
    try:
        yield port, procs, tmp_path
    finally:
        stop(procs)


def test_sim_worker_completes_trials_and_survives_a_bad_one(broker):
    port, procs, tmp = broker
    procs.append(spawn(["worker", "sim", "--connect", endpoint(port), "--jobs", "2", "--name", "simtest",
                        "--nice", "7"], str(tmp / "worker.log")))
    with Client(endpoint(port), timeout=20.0) as c:
        c.create_study("good", GOOD)
        c.create_study("wrong", WRONG_NAME)
        c.create_study("none", NO_SCENARIO)
        c.create_study("forrester", FORRESTER)
        wait_workers(c, 1, timeout=30.0, fidelity="sim")
        function = c.submit("forrester", "sim", {"x1": 0.5}, priority=1)  # for a function worker: not taken
        first = c.submit("good", "sim", {"ankle_tilt.p": 0.3, "ankle_tilt.d": 0.05}, repeats=2, seed=5)
        bad = c.submit("wrong", "sim", {"ankle_tilt.p": 0.3, "ankle_tilt.q": 0.05}, repeats=2, seed=5)
        unnamed = c.submit("none", "sim", {"ankle_tilt.p": 0.3, "ankle_tilt.d": 0.05}, seed=5)
        after = c.submit("good", "sim", {"ankle_tilt.p": 0.0, "ankle_tilt.d": 0.0}, repeats=3, seed=6)
        records = {t: c.wait(t, timeout=120) for t in (first, bad, unnamed, after)}
        records[function] = c.get(function)
        # --nice 7: the worker and the pool processes that ran the repeats all run 7 below this test
        worker = procs[-1].pid
        pool = _descendants(worker)
        assert len(pool) >= 2, pool
        for pid in [worker, *pool]:
            assert os.getpriority(os.PRIO_PROCESS, pid) == os.getpriority(os.PRIO_PROCESS, 0) + 7, pid
    log = (tmp / "worker.log").read_text(errors="replace")
    done = records[first]
    assert done.state == "done", (done, log)
    assert len(done.costs) == 2 and done.costs[0] != done.costs[1]
    assert done.cost == pytest.approx(sum(done.costs) / 2)
    assert done.components["penalty"] > 0 and done.components["repeats"] == 2
    assert records[bad].state == "failed", records[bad]
    assert any("no parameter 'ankle_tilt.q'" in r for r in records[bad].reasons), records[bad].reasons
    assert records[unnamed].state == "failed"
    assert any("names no scenario" in r for r in records[unnamed].reasons), records[unnamed].reasons
    assert records[after].state == "done" and len(records[after].costs) == 3  # the worker carried on
    # it pulls with tasks=["gait"]: before, it took the forrester trial first and failed it three times
    assert records[function].state == "queued" and records[function].attempts == [], records[function]


def _descendants(pid: int) -> list[int]:
    """Every live process below pid (from /proc: ppid is the 4th field of /proc/N/stat)."""
    parent = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parent[int(entry.name)] = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            except (OSError, ValueError, IndexError):
                continue
    out, frontier = [], [pid]
    while frontier:
        kids = [p for p, pp in parent.items() if pp in frontier]
        out += kids
        frontier = kids
    return out


@pytest.mark.parametrize("bad", [["--jobs", "0"], ["--nice", "20"], ["--nice", "-1"]])
def test_worker_command_rejects_bad_options(bad):
    out = subprocess.run([sys.executable, "-m", "simreal.cli", "worker", "sim", *bad],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and bad[0] in out.stderr, out.stderr


def test_more_jobs_than_cores_is_warned_about_before_anything_else():
    jobs = len(os.sched_getaffinity(0)) + 1
    # --nice 20 ends the command right after the warning, before it would look for a broker
    out = subprocess.run([sys.executable, "-m", "simreal.cli", "worker", "sim", "--jobs", str(jobs), "--nice", "20"],
                         capture_output=True, text=True, timeout=60)
    assert out.returncode == 2 and f"warning: --jobs {jobs} is more than the" in out.stderr, out.stderr
    fine = subprocess.run([sys.executable, "-m", "simreal.cli", "worker", "sim", "--jobs", "1", "--nice", "20"],
                          capture_output=True, text=True, timeout=60)
    assert fine.returncode == 2 and "warning" not in fine.stderr, fine.stderr
