"""`simreal run` at its edges: flags refused before anything starts, a child that exits while the run
starts, Ctrl-C while the report is written, and the resume hint for a DIR a shell would split.

- A bad --seed, --port, --jobs or --function-delay is a usage error (exit 2, one `error:` line): no traceback
  after the broker started, no run folder, no wait for workers that refused their flag.
- A child that exits while the run starts is named at once, with what its log said, not after the whole
  wait for the workers as a count of them.
- Ctrl-C once the study is done, while the report's evaluation walks run, ends the run (130) and says how
  to write the report later; the stop handlers of the study must not swallow it.
"""
from __future__ import annotations

import argparse
import json
import re
import shlex
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from simreal.broker.processes import free_port, pid_alive
from simreal.cli.run import Processes, resume_command, start_roles
from simreal.studies import load_study

pytestmark = pytest.mark.slow

SHORT = ["--set", "task.sequence.on_spot_s=1.5", "--set", "task.sequence.forward_s=1.5",
         "--set", "fidelities.sim.repeats=2", "--set", "budget.max_sim_trials=4",
         "--set", "termination.min_iterations=4", "--set", "termination.max_iterations=7"]


def test_resume_hint_quotes_a_run_folder_with_a_space():
    out = Path("/tmp/my runs/ankle 2d")
    assert shlex.split(resume_command(out, 7447)) == ["simreal", "run", "--out", str(out)]
    assert shlex.split(resume_command(out, 7500))[-2:] == ["--port", "7500"]


@pytest.mark.parametrize("study, flags, says", [
    ("forrester", ["--seed", "-1"], "--seed"),
    ("forrester", ["--port", "70000"], "--port"),
    ("forrester", ["--function-delay", "-1", "1"], "--function-delay"),
    ("ankle2d", ["--jobs", "0", "-k", "1"], "--jobs"),
])
def test_run_refuses_a_bad_flag_before_it_starts_anything(tmp_path, study, flags, says):
    out = tmp_path / "run"
    port = [] if "--port" in flags else ["--port", str(free_port())]
    # (a run that went ahead despite the flag and hit the timeout is killed: its children stop by their lifelines)
    done = subprocess.run([sys.executable, "-m", "simreal.cli", "run", study, "--out", str(out), *port,
                           "--no-display", "--no-report", *flags], capture_output=True, text=True, timeout=60)
    assert done.returncode == 2, done.stdout[-2000:] + done.stderr[-2000:]
    assert "Traceback" not in done.stderr and done.stderr.startswith(f"error: {says}"), done.stderr
    assert not out.exists(), "the run wrote its folder before refusing a flag"


def test_a_child_that_exits_while_the_run_starts_is_named_at_once(tmp_path):
    # A function sim worker refuses a negative --delay and exits 2 (the run's own flag check is bypassed here,
    # as for any child that exits on start: a crash, a flag it refuses).
    port = free_port()
    (tmp_path / "logs").mkdir()
    procs = Processes(tmp_path / "logs")
    args = argparse.Namespace(sim_workers=1, jobs=1, seed=0, function_delay=(-1.0, 0.2))
    try:
        with pytest.raises(RuntimeError) as caught:
            start_roles(load_study("forrester"), args, tmp_path, procs, f"tcp/127.0.0.1:{port}")
    finally:
        procs.stop_all()
    text = str(caught.value)
    assert re.search(r"sim-1 \(sim\) pid \d+ exited with 2 \(--delay must be >= 0\)", text), text
    assert not any(pid_alive(pid) for pid in procs.started), "a child of the test's run outlived it"


def test_ctrl_c_while_the_report_is_written_ends_the_run(tmp_path):
    out = tmp_path / "run"
    run = subprocess.Popen([sys.executable, "-m", "simreal.cli", "run", "ankle2d", "--out", str(out), "--port",
                            str(free_port()), "-k", "1", "--no-display", *SHORT],
                           stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 240
        while not (out / "result.json").exists():  # written once, when the study has stopped
            assert run.poll() is None, run.stdout.read()[-3000:]
            assert time.monotonic() < deadline, "the study did not finish"
            time.sleep(0.1)
        assert json.loads((out / "result.json").read_text())["stopped_by"] != "stopped by the operator"
        run.send_signal(signal.SIGINT)  # now the children stop, then the report's evaluation walks run
        stdout, _ = run.communicate(timeout=240)
    finally:
        if run.poll() is None:
            run.kill()
            run.wait()
        run.stdout.close()
    assert run.returncode == 130, stdout[-3000:]
    assert f"write its report with: simreal report {out}" in stdout, stdout[-3000:]
    assert "Traceback" not in stdout, stdout[-3000:]
    assert not (out / "report.md").exists()
    children = [int(p) for p in re.findall(r"\(pid (\d+)\)", (out / "run.log").read_text())]
    assert children and not any(pid_alive(pid) for pid in children), "a process of the run outlived it"


def test_a_second_run_on_a_folder_in_use_is_refused_before_it_writes_anything(tmp_path):
    """It rewrote DIR/study.toml and run.json (what the first run resumes from) with its own flags, and only
    then did its broker find the ledger locked."""
    out = tmp_path / "run"
    first = subprocess.Popen([sys.executable, "-m", "simreal.cli", "run", "forrester", "--out", str(out), "--port",
                              str(free_port()), "-k", "1", "--function-delay", "0.2", "30", "--no-display",
                              "--no-report"], stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        deadline = time.monotonic() + 120
        while not (out / "ledger.sqlite").exists():  # its broker is up: the run is under way
            assert first.poll() is None and time.monotonic() < deadline, "the first run did not start"
            time.sleep(0.2)
        saved = {name: (out / name).read_bytes() for name in ("study.toml", "run.json")}
        second = subprocess.run([sys.executable, "-m", "simreal.cli", "run", "forrester", "--out", str(out),
                                 "--port", str(free_port()), "-k", "2", "--function-delay", "0.1", "1", "--no-display",
                                 "--no-report"], capture_output=True, text=True, timeout=60)
        assert second.returncode == 2, second.stdout[-2000:] + second.stderr[-2000:]
        assert f"in use by another simreal run (pid {first.pid})" in second.stderr, second.stderr
        assert {name: (out / name).read_bytes() for name in saved} == saved
        assert first.poll() is None, "the second run disturbed the first"
    finally:
        first.send_signal(signal.SIGINT)
        try:
            first.communicate(timeout=60)
        except subprocess.TimeoutExpired:
            first.kill()
            first.communicate()
    assert first.returncode == 130


def test_the_emulated_robot_walks_the_studys_walk_however_long():
    """A robot worker refuses walks past its --max-walk-s and --max-distance-m (30 s, 3 m by default); the
    emulated robot of `simreal run` is given the study's walk where that is longer, as it is given the study's
    bounds, so that `--set task.sequence.forward_s=20` is walked, not failed trial after trial."""
    from simreal.cli.run import _walk_limits
    from simreal.workers.gait.scenarios import get_scenario
    from simreal.workers.robot.cli import add_arguments
    from simreal.workers.robot.limits import WalkLimits

    for changes in ({}, {"forward_s": 20.0}, {"on_spot_s": 40.0, "forward_speed": -0.5}):
        task = {"kind": "gait", "scenario": "ankle2d", "sequence": changes}
        parser = argparse.ArgumentParser()
        add_arguments(parser)
        args = parser.parse_args(["--port", "x", *_walk_limits(task)])
        limits = WalkLimits(args.max_walk_s, args.max_distance_m)
        assert limits.problem(get_scenario("ankle2d").with_sequence(**changes).sequence) is None
        assert args.max_walk_s >= 30.0 and args.max_distance_m >= 3.0
