"""`simreal run`: the embedded default, as a user runs it (a process of its own, on loopback).

- A short ankle2d run completes: broker, a sim worker, the fake robot with the robot worker, the
  optimizer; both fidelities are used; DIR holds the ledger, the study as run, the logs and result.json.
- A safety check that refuses every real candidate (its simulation on a 0.3 rad slope): the robot never
  walks, the run stops and says why, and result.json lists the refusals.
- Ctrl-C stops every process the run started; the same command on the same DIR resumes the study and
  repeats no finished trial.
- Ctrl-C while the robot walks: the children are out of the terminal's reach (sessions of their own), the
  run stops the robot worker first, and its trial is recorded `interrupted`, not lost; every child is gone.
- `simreal run` killed hard (SIGKILL): no child outlives it, and the broker outlives the robot worker, so
  the trial the robot had is recorded.
- The same after the run started its broker again (it had crashed): the new broker, whose lifeline the
  robot worker does not hold, waits for the robot worker's pid.
- `simreal run --out DIR` resumes with the seed and the schedule the run had (DIR/run.json); a
  contradicting --seed is refused.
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
from simreal.broker.processes import free_port, pid_alive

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


def test_a_short_ankle2d_run_completes(tmp_path):
    out = tmp_path / "run"
    # a study that searches wider than the scenario's box (K_P ≤ 1.5): the run's emulated robot gets the
    # study's bounds as its limits (a real robot's worker keeps the box unless its operator widens it)
    proc = _run(out, free_port(), "--set", "parameters.ankle_tilt.p=[0.0, 2.0]")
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
    robot = [argv.split() for name, argv in started if name == "robot"]
    assert len(robot) == 1 and {"--limit=ankle_tilt.p=0.0:2.0", "--limit=ankle_tilt.d=0.0:0.3"} <= set(robot[0])
    assert "on_spot_s = 1.5" in (out / "study.toml").read_text()
    assert {"broker.log", "sim-1.log", "fake-robot.log", "robot.log"} <= {p.name for p in (out / "logs").iterdir()}
    assert not any(pid_alive(pid) for pid in _children(out)), "a process of the run outlived it"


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
    assert len(children) == 4 and not any(pid_alive(pid) for pid in children)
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


def _wait_for_real_trial(proc: subprocess.Popen, out: Path, timeout: float, walking_s: float) -> str:
    """The id of a real trial that has been running for `walking_s` seconds (the robot is walking it)."""
    deadline, seen = time.monotonic() + timeout, {}
    while True:
        ledger = out / "ledger.sqlite"
        running = [t.trial_id for t in (read_ledger(str(ledger))[1] if ledger.exists() else [])
                   if t.fidelity == "real" and t.state == "running"]
        now = time.monotonic()
        seen = {tid: seen.get(tid, now) for tid in running}
        for tid, since in seen.items():
            if now - since >= walking_s:
                return tid
        assert proc.poll() is None, proc.stdout.read()[-3000:]
        assert now < deadline, "the robot never walked"
        time.sleep(0.2)


def _stop_leftovers(pids: list[int]) -> None:
    """Children a failing test left behind (the run's own, started by this test through it), by pid."""
    for pid in pids:
        if pid_alive(pid):
            os.kill(pid, signal.SIGKILL)


def test_ctrl_c_while_the_robot_walks_stops_it_first_and_its_trial_is_interrupted(tmp_path):
    out = tmp_path / "run"
    run = _run(out, free_port(), "--set", "task.sequence.forward_s=8")
    children: list[int] = []
    try:
        walking = _wait_for_real_trial(run, out, timeout=240, walking_s=2.0)
        children = _children(out)
        assert len(children) == 4
        # A terminal's Ctrl-C goes to its foreground process group: the run's, which no child is in
        for pid in children:
            assert os.getsid(pid) != os.getsid(run.pid) and os.getpgid(pid) != os.getpgid(run.pid), pid
        run.send_signal(signal.SIGINT)  # what of Ctrl-C reaches the run: the parent alone
        stdout, _ = run.communicate(timeout=120)
        assert run.returncode == 130, stdout[-3000:]
        record = next(t for t in read_ledger(str(out / "ledger.sqlite"))[1] if t.trial_id == walking)
        assert record.state == "interrupted", (record.state, record.reasons)
        assert not any(pid_alive(pid) for pid in children), "a process of the run outlived it"
    finally:
        _end(run)
        _stop_leftovers(children)


def _run_forrester(out: Path, port: int, *extra: str) -> subprocess.Popen:
    return subprocess.Popen([sys.executable, "-m", "simreal.cli", "run", "--out", str(out), "--port", str(port),
                             "--no-display", "--no-report", *extra],
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)


def _kill_hard_then_the_robots_trial_is_recorded(run: subprocess.Popen, out: Path, children: list[int],
                                                 walking: str) -> None:
    """SIGKILL the run (no stop code of its own runs): no child may outlive it, and the robot worker must
    have stopped and reported the trial it walked before the broker stopped."""
    run.kill()
    run.wait()
    deadline = time.monotonic() + 60
    while any(pid_alive(pid) for pid in children) and time.monotonic() < deadline:
        time.sleep(0.2)
    assert not any(pid_alive(pid) for pid in children), "a child outlived the run"
    record = next(t for t in read_ledger(str(out / "ledger.sqlite"))[1] if t.trial_id == walking)
    assert record.state in ("done", "interrupted"), (record.state, record.reasons)


def test_a_run_killed_hard_leaves_no_child_and_the_robots_trial_is_recorded(tmp_path):
    out = tmp_path / "run"
    run = _run_forrester(out, free_port(), "forrester", "-k", "1", "--function-delay", "0.2", "30")
    children: list[int] = []
    try:
        walking = _wait_for_real_trial(run, out, timeout=120, walking_s=1.0)
        children = _children(out)
        assert len(children) == 3
        _kill_hard_then_the_robots_trial_is_recorded(run, out, children, walking)
    finally:
        _end(run)
        _stop_leftovers(children)


def test_a_broker_started_again_still_outlives_the_robot_worker_when_the_run_is_killed_hard(tmp_path):
    # The robot worker held the first broker's lifeline, not the new one's: the new broker waits for its pid.
    out = tmp_path / "run"
    run = _run_forrester(out, free_port(), "forrester", "-k", "1", "--function-delay", "0.2", "6")
    children: list[int] = []
    try:
        first = _wait_for_real_trial(run, out, timeout=120, walking_s=1.0)
        broker = int(re.search(r"started broker \(pid (\d+)\)", (out / "run.log").read_text()).group(1))
        os.kill(broker, signal.SIGKILL)  # a crash of the run's broker (started by this test through the run)
        deadline = time.monotonic() + 120
        while True:  # the first real trial done through the new broker, the next one walking
            trials = read_ledger(str(out / "ledger.sqlite"))[1]
            if any(t.trial_id == first and t.state == "done" for t in trials):
                break
            assert run.poll() is None and time.monotonic() < deadline, "the run did not go on"
            time.sleep(0.2)
        walking = _wait_for_real_trial(run, out, timeout=120, walking_s=1.0)
        children = _children(out)
        assert len(children) == 4 and broker in children  # broker, function sim worker, robot worker, new broker
        _kill_hard_then_the_robots_trial_is_recorded(run, out, children, walking)
    finally:
        _end(run)
        _stop_leftovers(children)


def test_run_out_dir_resumes_with_the_seed_and_the_schedule_the_run_had(tmp_path):
    out, port = tmp_path / "run", free_port()
    first = _run_forrester(out, port, "forrester", "--seed", "4", "--sequential", "-k", "1",
                           "--set", "termination.min_iterations=12", "--set", "termination.max_iterations=12")
    try:
        deadline = time.monotonic() + 120
        while not (out / "ledger.sqlite").exists() or sum(
                t.state == "done" for t in read_ledger(str(out / "ledger.sqlite"))[1]) < 3:
            assert first.poll() is None, first.stdout.read()[-3000:]
            assert time.monotonic() < deadline, "no trial finished"
            time.sleep(0.2)
        first.send_signal(signal.SIGINT)
        stdout, _ = first.communicate(timeout=60)
    finally:
        _end(first)
    assert first.returncode == 130, stdout[-3000:]
    assert f"resume with: simreal run --out {out} --port {port}\n" in stdout, stdout[-3000:]

    second = _run_forrester(out, port)  # as the hint says: no study, seed or schedule
    try:
        stdout, _ = second.communicate(timeout=240)
    finally:
        _end(second)
    assert second.returncode == 0, stdout[-3000:]
    assert "resuming; seed 4, sequential, -k 1" in stdout, stdout[-3000:]
    result = json.loads((out / "result.json").read_text())
    assert result["seed"] == 4 and result["iterations"] == 12, result
    trials = sorted(read_ledger(str(out / "ledger.sqlite"))[1], key=lambda t: t.created)
    for before, after in zip(trials, trials[1:]):  # sequential: each trial asked once the one before finished
        assert after.created >= before.finished, (before, after)
    assert "started sim-2" not in (out / "run.log").read_text(), "resumed with the default -k 2"

    conflict = subprocess.run([sys.executable, "-m", "simreal.cli", "run", "--out", str(out), "--port", str(port),
                               "--seed", "0", "--no-display", "--no-report"],
                              capture_output=True, text=True, timeout=240)
    assert conflict.returncode == 2 and "--seed 4" in conflict.stderr, conflict.stderr + conflict.stdout[-2000:]


@pytest.mark.parametrize("name, role", [("sim-1", "sim"), ("broker", "broker")])
def test_a_sim_worker_or_the_broker_that_dies_is_started_again_and_nothing_is_lost(tmp_path, name, role):
    # A sim worker's trial goes back to the queue; the broker comes back on its ledger (the workers re-deliver,
    # the optimizer rebuilds from it). Either way the robot's walk goes on and no trial is lost or walked again.
    out = tmp_path / "run"
    run = _run(out, free_port(), "--set", "task.sequence.forward_s=6")
    children: list[int] = []
    try:
        walking = _wait_for_real_trial(run, out, timeout=240, walking_s=1.0)
        children = _children(out)
        pid = int(re.search(r"started %s \(pid (\d+)\)" % name, (out / "run.log").read_text()).group(1))
        os.kill(pid, signal.SIGKILL)  # a crash of a child of the run (started by this test through the run)
        stdout, _ = run.communicate(timeout=300)
        children = _children(out)
        assert run.returncode == 0, stdout[-3000:]
        assert re.search(r"%s \(%s\) pid %d exited with -9; started it again \(pid \d+, restart 1 of 3"
                         % (name, role, pid), stdout), stdout[-3000:]
        trials = read_ledger(str(out / "ledger.sqlite"))[1]
        record = next(t for t in trials if t.trial_id == walking)
        assert record.state == "done" and len(record.attempts) == 1, (record.state, record.reasons)  # not re-walked
        assert {t.state for t in trials} == {"done"}, [(t.trial_id, t.state, t.reasons) for t in trials]
        assert json.loads((out / "result.json").read_text())["iterations"] == len(trials)
        assert len(children) == 5 and not any(pid_alive(p) for p in children), "a process of the run outlived it"
    finally:
        _end(run)
        _stop_leftovers(children)
