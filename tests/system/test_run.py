"""`simreal run`: the embedded default, as a user runs it (a process of its own, on loopback).

- A short ankle2d run completes: broker, a sim worker, the fake robot with the robot worker, the
  optimizer; both fidelities are used; DIR holds the ledger, the study as run, the logs and result.json.
- A safety check that refuses every real candidate (its simulation on a 0.3 rad slope): the robot never
  walks, the run stops and says why, and result.json lists the refusals.
- Ctrl-C stops every process the run started; the same command on the same DIR resumes the study and
  repeats no finished trial.
"""
from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from simreal.broker.ledger import read_ledger
from simreal.broker.processes import free_port

pytestmark = pytest.mark.slow

SHORT = ["--set", "task.sequence.on_spot_s=1.5", "--set", "task.sequence.forward_s=1.5",
         "--set", "fidelities.sim.repeats=2", "--set", "budget.max_sim_trials=4",
         "--set", "termination.min_iterations=4", "--set", "termination.max_iterations=7"]


def _run(out: Path, port: int, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "simreal.cli", "run", "ankle2d", "--out", str(out), "--port",
                             str(port), "-k", "1", "--no-display", "--no-report", *SHORT, *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _children(out: Path) -> list[int]:
    return [int(p) for p in re.findall(r"\(pid (\d+)\)", (out / "run.log").read_text())]


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    # a zombie is gone for our purpose; /proc says whether it is one
    try:
        return Path(f"/proc/{pid}/stat").read_text().split()[2] != "Z"
    except OSError:
        return False


def test_a_short_ankle2d_run_completes(tmp_path):
    out = tmp_path / "run"
    proc = _run(out, free_port())
    try:
        stdout, _ = proc.communicate(timeout=300)
    except subprocess.TimeoutExpired:
        pytest.fail("simreal run did not finish in 300 s")
    finally:
        _end(proc)
    assert proc.returncode == 0, stdout[-3000:]
    result = json.loads((out / "result.json").read_text())
    assert result["study"] == "ankle2d" and result["iterations"] == 7
    _, trials = read_ledger(str(out / "ledger.sqlite"))
    assert {t.fidelity for t in trials if t.state == "done"} == {"sim", "real"}
    real = [t for t in trials if t.fidelity == "real" and t.state == "done"]
    assert all(t.components and "stability" in t.components and t.components["cycles"] >= 300 for t in real)
    # the simulations ran niced next to the robot's loops (the argv each process was started with)
    started = re.findall(r"started (\S+) \(pid \d+\): simreal (.*)", (out / "run.log").read_text())
    assert {name for name, argv in started if argv.startswith("worker sim ") and "--nice 10" in argv} == {"sim-1"}
    assert not any("--nice" in argv for name, argv in started if not argv.startswith("worker sim ")), started
    assert "on_spot_s = 1.5" in (out / "study.toml").read_text()
    assert {"broker.log", "sim-1.log", "fake-robot.log", "robot.log"} <= {p.name for p in (out / "logs").iterdir()}
    assert not any(_alive(pid) for pid in _children(out)), "a process of the run outlived it"


def test_a_check_that_refuses_every_candidate_keeps_the_robot_still(tmp_path):
    out = tmp_path / "run"
    proc = _run(out, free_port(), "--set", "safety.check.repeats=2",
                "--set", "safety.check.sim={ ground_tilt = [0.0, 0.3] }")
    try:
        stdout, _ = proc.communicate(timeout=300)
    finally:
        _end(proc)
    assert proc.returncode == 0, stdout[-3000:]
    result = json.loads((out / "result.json").read_text())
    assert result["stopped_by"] == "no safe real candidate and no simulation left", result
    _, trials = read_ledger(str(out / "ledger.sqlite"))
    assert not [t for t in trials if t.fidelity == "real"], "a refused candidate reached the robot"
    assert sum(t.state == "done" and t.fidelity == "sim" for t in trials) == 4
    refused = result["refused_by_check"]
    assert refused and all(r["falls"] > 0 and r["walks"] == 2 for r in refused)
    assert len(refused) <= 10  # then the robot stands down (MAX_REFUSALS_IN_A_ROW)
    assert "refused: 2 of 2 walks fell in the pessimistic simulation" in (out / "run.log").read_text()
    assert "ground_tilt" in (out / "study.toml").read_text()


def test_ctrl_c_stops_everything_and_the_run_resumes(tmp_path):
    out, port = tmp_path / "run", free_port()
    first = _run(out, port)
    try:
        _interrupt_and_resume(first, out, port)
    finally:
        _end(first)


def _end(proc: subprocess.Popen) -> None:
    """A run left behind by a failing test: Ctrl-C (it stops its children), then kill; close its pipe."""
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        try:
            proc.wait(60)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
    proc.stdout.close()


def _interrupt_and_resume(first: subprocess.Popen, out: Path, port: int) -> None:
    deadline = time.monotonic() + 120
    while True:  # until some trials are done, at a moment the robot is not walking (that would interrupt a
        # real trial, which then waits for an operator's retry or abandon: another test's subject)
        ledger = out / "ledger.sqlite"
        trials = read_ledger(str(ledger))[1] if ledger.exists() else []
        if sum(t.state == "done" for t in trials) >= 2 and not any(t.fidelity == "real" and t.state != "done"
                                                                     for t in trials):
            break
        assert first.poll() is None, first.stdout.read()[-3000:]
        assert time.monotonic() < deadline, "no trial finished"
        time.sleep(0.3)
    first.send_signal(signal.SIGINT)
    stdout, _ = first.communicate(timeout=60)
    assert first.returncode == 130, stdout[-3000:]
    assert "resume with: simreal run --out" in stdout
    children = _children(out)
    assert len(children) == 4 and not any(_alive(pid) for pid in children)
    done_before = {t.trial_id: t.cost for t in read_ledger(str(out / "ledger.sqlite"))[1] if t.state == "done"}

    second = subprocess.Popen([sys.executable, "-m", "simreal.cli", "run", "--out", str(out), "--port", str(port),
                               "-k", "1", "--no-display", "--no-report"],
                              stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        stdout, _ = second.communicate(timeout=300)
    finally:
        _end(second)
    assert second.returncode == 0, stdout[-3000:]
    assert "resuming" in stdout
    trials = read_ledger(str(out / "ledger.sqlite"))[1]
    for trial_id, cost in done_before.items():  # finished trials stay as they were, not re-run
        same = next(t for t in trials if t.trial_id == trial_id)
        assert same.state == "done" and same.cost == cost and len(same.attempts) == 1
    # no point asked twice, except after a failed trial (a starved loop's watchdog on a loaded machine): it
    # told the optimizer nothing, so the next decision may well be the same gains, asked anew
    points = [(t.fidelity, tuple(sorted(t.params.items()))) for t in trials if t.state != "failed"]
    assert len(points) == len(set(points))
    result = json.loads((out / "result.json").read_text())
    assert result["iterations"] == sum(t.state == "done" for t in trials)
