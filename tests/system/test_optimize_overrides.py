"""`simreal optimize STUDY --set KEY=VALUE`: the several-machines recipe's short study, and what a study whose
bounds or task differ from the ledger's gets (an error that says what to do)."""
from __future__ import annotations

import subprocess
import sys

from simreal.broker.client import Client
from simreal.broker.processes import endpoint, free_port, start_broker, stop

SIMREAL = [sys.executable, "-m", "simreal.cli"]


def _optimize(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([*SIMREAL, "optimize", *args], capture_output=True, text=True, timeout=120)


def test_a_misspelt_override_is_refused_with_the_key_named():
    out = _optimize("forrester", "--set", "termination.max_iteration=5", "--connect", f"tcp/127.0.0.1:{free_port()}")
    assert out.returncode == 2, out
    assert "unknown key 'termination.max_iteration' (allowed: max_iterations," in out.stderr, out.stderr
    assert "Traceback" not in out.stderr


def test_an_override_that_changes_the_task_of_a_study_in_the_ledger_says_how_to_go_on(tmp_path):
    port = free_port()
    broker = start_broker(port, str(tmp_path / "ledger.sqlite"), log_path=str(tmp_path / "b.log"))
    try:
        with Client(endpoint(port), timeout=20.0) as client:
            # the study as the ledger has it: forrester's bounds, another task (a --set of task.* would do this)
            client.create_study("forrester", {"bounds": {"x1": [0.0, 1.0]}, "task": {"kind": "function",
                                                                                     "function": "branin"}})
        out = _optimize("forrester", "--set", "termination.max_iterations=5", "--connect", endpoint(port),
                        "--timeout", "10")
    finally:
        stop([broker])
    assert out.returncode == 1, out
    last = out.stderr.strip().splitlines()[-1]
    assert "exists with a different spec" in last and "--set name=NAME" in last, out.stderr
    # what differs, key by key: the usual cause is a restart without the --set that created the study
    assert 'task.function "branin" on the ledger, "forrester" here' in last, last
    assert "to resume it, give the --set overrides that created it" in last, last
    assert "Traceback" not in out.stderr


def test_optimize_out_writes_the_study_as_run_with_its_overrides_for_the_report(tmp_path):
    from simreal.broker.processes import start_function_worker
    from simreal.studies import parse_study

    port = free_port()
    procs = [start_broker(port, str(tmp_path / "ledger.sqlite"), log_path=str(tmp_path / "b.log"))]
    try:
        for fidelity in ("sim", "real"):
            procs.append(start_function_worker(port, "--function", "forrester", "--fidelity", fidelity,
                                               "--name", f"f-{fidelity}", log_path=str(tmp_path / f"{fidelity}.log")))
        out = _optimize("forrester", "--set", "termination.max_iterations=6", "--set", "name=forrester_b",
                        "--connect", endpoint(port), "--out", str(tmp_path / "res"))
    finally:
        stop(procs)
    assert out.returncode == 0, out.stderr
    # the report's study.toml: the overrides in it (the shipped file would be another study: another name)
    study = parse_study((tmp_path / "res" / "study.toml").read_text())
    assert (study.name, study.settings()["termination.max_iterations"]) == ("forrester_b", 6), study.source
    assert (tmp_path / "res" / "result.json").is_file() and not (tmp_path / "res" / "study.toml.tmp").exists()
