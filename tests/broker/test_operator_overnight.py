"""What an operator meets during an overnight study, against a real broker on loopback: a hand-submitted
trial whose wait is given up with Ctrl-C, a mistyped study name, a frozen worker in `simreal status`."""
from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import pytest

from broker_cluster import STUDY
from simreal.broker.processes import wait_workers

pytestmark = pytest.mark.slow


def _wait_for(predicate, timeout: float = 20.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "timed out"
        time.sleep(0.05)


def test_ctrl_c_while_submit_waits_names_the_trial_that_stays_queued(cluster):
    """`trials submit --fidelity real --wait` with no robot worker up, then Ctrl-C: the trial stays queued
    and the robot will walk it when its worker comes, so the operator must learn its id and how to give it
    up (before: exit 130 and not a word, the id printed only after a result)."""
    cluster.start_broker()
    with cluster.client() as c:
        c.create_study("s", STUDY)
    proc = subprocess.Popen([sys.executable, "-m", "simreal.cli", "trials", "submit", "--study", "s",
                             "--fidelity", "real", "--params", "x1=0.4", "--wait", "--connect", cluster.endpoint],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        _wait_for(lambda: cluster.rows("SELECT COUNT(*) FROM trials") == [(1,)])
        time.sleep(0.5)  # in its long-poll for the result
        proc.send_signal(signal.SIGINT)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    [(tid, state)] = cluster.rows("SELECT trial_id, state FROM trials")
    assert state == "queued"
    assert proc.returncode == 130, err
    assert "Traceback" not in err, err
    assert tid in err and f"simreal trials abandon {tid}" in err, err


def test_a_mistyped_study_is_an_error_not_an_empty_list(cluster):
    """`trials list|export --study S` for a study the ledger does not hold said "no trials" (exit 0) and
    wrote an empty CSV: an operator who typed ankle2D for ankle2d concludes nothing has run."""
    cluster.start_broker()
    cluster.worker()
    with cluster.client() as c:
        c.create_study("s", STUDY)
        c.create_study("empty", STUDY)
        c.wait(c.submit("s", "sim", {"x1": 0.5}), timeout=10)
    ep = ["--connect", cluster.endpoint]
    for source in (ep, ["--ledger", cluster.ledger]):
        out = cluster.cli("trials", "list", "--study", "S", *source)
        assert out.returncode == 1 and out.stdout == "", out
        assert out.stderr.startswith("error: unknown study 'S'") and "empty, s" in out.stderr, out.stderr
        target = cluster.tmp / "out.csv"
        out = cluster.cli("trials", "export", "--study", "S", "-o", str(target), *source)
        assert out.returncode == 1 and "unknown study 'S'" in out.stderr and not target.exists(), out
        # a study that exists and has no trials (of that state) is still an empty answer, not an error
        out = cluster.cli("trials", "list", "--study", "empty", *source)
        assert out.returncode == 0 and out.stdout.strip() == "no trials", out
        out = cluster.cli("trials", "list", "--study", "s", "--state", "failed", *source)
        assert out.returncode == 0 and out.stdout.strip() == "no trials", out
        out = cluster.cli("trials", "list", "--study", "s", *source)
        assert out.returncode == 0 and " done " in out.stdout, out


def test_status_tells_a_frozen_worker_from_a_live_one(cluster):
    """A SIGSTOPped worker keeps its liveliness token (its socket stays open), so the broker counts it
    alive; `status` showed it as `yes` and idle (its trial requeued), like a healthy one. It must say
    that the worker has been silent, and for how long."""
    cluster.start_broker()
    frozen = cluster.worker("--name", "fw-frozen")
    cluster.worker("--name", "fw-fine")
    ep = ["--connect", cluster.endpoint]
    with cluster.client() as c:
        c.create_study("s", STUDY)
        wait_workers(c, 2)
    os.kill(frozen.pid, signal.SIGSTOP)
    try:
        time.sleep(4.5)  # past the 3 s lease; a live worker pulls every second
        text = cluster.cli("status", *ep).stdout
        status = json.loads(cluster.cli("status", "--json", *ep).stdout)
    finally:
        os.kill(frozen.pid, signal.SIGCONT)
    lines = {line.split()[0]: line for line in text.splitlines() if line.startswith("fw-")}
    assert "silent" not in lines["fw-fine"] and lines["fw-fine"].split()[2] == "yes", text
    assert "yes" not in lines["fw-frozen"].split()[2], text
    seen = {w["name"]: w["last_seen_s"] for w in status["workers"]}
    assert seen["fw-frozen"] > status["lease"] and seen["fw-fine"] < status["lease"], status
    frozen_line = lines["fw-frozen"].split()
    assert frozen_line[2] == "silent" and frozen_line[4:6] == ["s", "ago"], text
    assert status["lease"] < float(frozen_line[3]) <= seen["fw-frozen"], text  # how long: since before the text


def test_status_against_a_frozen_broker_ends_within_its_timeout(cluster):
    """A SIGSTOPped broker accepts the TCP connection (the kernel does) but never answers the session's
    handshake: `status --timeout 1` waited for Zenoh's own 10 s handshake timeout (11 s in all) before it
    said anything; it must end within its --timeout and the interpreter's start."""
    broker = cluster.start_broker()
    assert cluster.cli("status", "--connect", cluster.endpoint).returncode == 0
    os.kill(broker.pid, signal.SIGSTOP)
    try:
        started = time.monotonic()
        out = cluster.cli("status", "--timeout", "1", "--connect", cluster.endpoint)
        elapsed = time.monotonic() - started
    finally:
        os.kill(broker.pid, signal.SIGCONT)
    assert out.returncode == 1 and out.stderr.startswith("error: cannot open a Zenoh session to the broker"), out
    assert ".rs:" not in out.stderr, out.stderr  # Zenoh's source location is no help to an operator
    assert elapsed < 6.0, f"status took {elapsed:.1f} s with --timeout 1"
