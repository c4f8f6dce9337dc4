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


def test_the_robot_worker_without_an_operator_shows_the_trial_hands_it_back_and_exits_1(tmp_path):
    from simreal.broker.client import Client
    from simreal.broker.processes import wait_workers

    port = free_port()
    broker = start_broker(port, str(tmp_path / "ledger.sqlite"), log_path=str(tmp_path / "broker.log"))
    tty = tmp_path / "tty"  # the worker waits for the port to exist; the prompt comes before it is opened
    tty.write_text("")
    worker = None
    try:
        worker = subprocess.Popen([*SIMREAL, "worker", "robot", "--port", str(tty), "--connect", endpoint(port),
                                   "--no-realtime"], stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                                  stderr=subprocess.PIPE, text=True)
        with Client(endpoint(port), timeout=15.0) as c:
            wait_workers(c, 1, fidelity="real")
            c.create_study("walk", {"bounds": {"ankle_tilt.p": [0.0, 1.0], "ankle_tilt.d": [0.0, 0.2]},
                                    "task": {"scenario": "ankle2d", "sequence": {"on_spot_s": 1, "forward_s": 2}}})
            tid = c.submit("walk", "real", {"ankle_tilt.p": 0.375, "ankle_tilt.d": 0.0625})
            stdout, stderr = worker.communicate(timeout=60)
            assert c.get(tid).state not in ("running", "failed", "interrupted", "done")  # handed back
    finally:
        if worker is not None and worker.poll() is None:
            worker.kill()
            worker.communicate()
        stop([broker])
    # a service manager reads a failure, not success (as `simreal trial` in the same case)
    assert worker.returncode == 1, (stdout, stderr)
    lines = stdout.splitlines()
    # the operator would have confirmed this very trial: its id, study, gains and walk
    head = next(line for line in lines if tid in line)
    for shown in ("study walk", "ankle_tilt.p = 0.375", "ankle_tilt.d = 0.0625", "walk of 3 s"):
        assert shown in head, (shown, head)
    # the prompt's line is ended before the error (stdin is not a terminal: no Enter was echoed)
    prompt = next(i for i, line in enumerate(lines) if "Press Enter" in line)
    assert lines[prompt].endswith("Press Enter to walk ") and lines[prompt + 1].startswith("stdin is closed")
    assert "--no-confirm" in stdout, stdout
    assert "stopped after 0 trial(s)" in stdout
    # pinged at start: a plain file is no serial port, said before any trial (tests/robot/test_board_check.py)
    assert f"warning: cannot open serial port {tty}" in lines[1], stdout
    assert "Traceback" not in stderr and "stdin is closed" in stderr, stderr


def test_a_real_trial_without_an_operator_does_not_walk_and_says_why(tmp_path):
    tty = tmp_path / "tty"  # never opened: the confirmation comes first
    tty.write_text("")
    out = subprocess.run([*SIMREAL, "trial", "--fidelity", "real", "--port", str(tty), "--params", "expert"],
                         stdin=subprocess.DEVNULL, capture_output=True, text=True, timeout=120)
    assert out.returncode == 1
    assert "stdin is closed" in out.stderr and "did not move" in out.stderr, out.stderr
    assert "Traceback" not in out.stderr and "EOFError" not in out.stderr
    assert out.stdout.endswith("press Enter \n"), out.stdout  # the prompt's line ended before the error
    assert "walk of" in out.stdout  # what the operator would confirm


def test_piped_confirmations_end_each_prompts_line():
    """stdin a pipe: the operator's Enter is not echoed, so each prompt ran on after the last one."""
    code = ("from simreal.workers.robot.real_trial import ask_operator\n"
            "ask_operator('first? ')\nask_operator('second? ')\nprint('walking')")
    out = subprocess.run([sys.executable, "-c", code], input="\n\n", capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    assert out.stdout == "first? \nsecond? \nwalking\n", out.stdout


def test_a_sim_trial_with_gui_and_no_display_says_so():
    env = {k: v for k, v in os.environ.items() if k != "DISPLAY"}
    out = subprocess.run([*SIMREAL, "trial", "--gui"], capture_output=True, text=True, timeout=120, env=env)
    assert out.returncode == 1
    assert "needs a display" in out.stderr and "Traceback" not in out.stderr, out.stderr
