"""Over a real Zenoh session: a worker name used by two workers, names with a final newline, and a result too
large for the trial's record to be read back."""
from __future__ import annotations

import time

import msgpack
import pytest
import zenoh

from broker_cluster import STUDY
from simreal.broker.processes import wait_workers
from simreal.broker.zconfig import client_config
from simreal.protocol.messages import decode_reply

pytestmark = pytest.mark.slow


def _ask(session: zenoh.Session, op: str, **fields) -> tuple[bool, dict]:
    replies = list(session.get(f"simreal/rpc/{op}", payload=msgpack.packb({"v": 1, **fields}), timeout=10.0))
    assert len(replies) == 1, f"{op}: {len(replies)} replies"
    reply = replies[0]
    return (True, decode_reply(reply.ok.payload.to_bytes())) if reply.ok is not None else (
        False, decode_reply(reply.err.payload.to_bytes()))


def _running(client, tid: str) -> None:
    deadline = time.monotonic() + 15
    while client.get(tid).state != "running":
        assert time.monotonic() < deadline, client.get(tid)
        time.sleep(0.02)


def test_a_sim_worker_started_under_the_robot_workers_name_is_refused_and_the_walk_goes_on(cluster):
    cluster.start_broker()
    robot = cluster.worker("--fidelity", "real", "--name", "lab", "--delay", "60")
    with cluster.client() as c:
        c.create_study("s", STUDY)
        wait_workers(c, 1, fidelity="real")
        tid = c.submit("s", "real", {"x1": 0.5})
        _running(c, tid)
        sim = cluster.worker("--fidelity", "sim", "--name", "lab")
        assert sim.wait(30) == 3, cluster.logs_text()  # before: it served, and each of its pulls cut the walk
        assert "in use by a real worker" in sim.log_path.read_text()
        record = c.get(tid)
        assert record.state == "running" and len(record.attempts) == 1 and record.reasons == [], record
        status = c.status()
        assert status["robot"] == "lab" and [(w["name"], w["fidelity"], w["alive"]) for w in status["workers"]] == [
            ("lab", "real", True)], status
        assert robot.poll() is None
        c.abandon(tid)  # ends the 60 s walk's trial; the robot worker is stopped with the cluster


def test_names_with_a_final_newline_and_oversized_results_are_refused_and_change_nothing(cluster):
    cluster.start_broker()
    with cluster.client() as c:
        c.create_study("s", STUDY)
        tid = c.submit("s", "sim", {"x1": 0.5}, meta={"a": [0.1] * 9990})
    with zenoh.open(client_config(cluster.endpoint)) as session:
        for attempt in (1, 2):  # two failures with 10 000-character reasons of 4-byte characters
            ok, reply = _ask(session, "next", worker="w", fidelity="sim")
            assert ok and reply["assignment"]["attempt"] == attempt, reply
            ok, reply = _ask(session, "failure", worker="w", trial_id=tid, attempt=attempt,
                             reason="\U0001F600" * 10_000)
            assert ok and reply["recorded"], reply
        assert _ask(session, "next", worker="w", fidelity="sim")[1]["assignment"]["attempt"] == 3
        time.sleep(0.2)
        before = cluster.rows("SELECT * FROM trials"), cluster.rows("SELECT * FROM studies")
        cases = [
            ("result", dict(worker="w", trial_id=tid, attempt=3, cost=1.0, costs=[1.5] * 100_000), "too_large"),
            ("submit", dict(study="s", fidelity="sim", params={"x1": 0.5}, trial_id=f"{tid}\n"), "invalid"),
            ("create_study", dict(study="s\n", spec=STUDY), "invalid"),
            ("next", dict(worker="w2\n", fidelity="sim"), "invalid"),
        ]
        for op, fields, code in cases:
            ok, reply = _ask(session, op, **fields)
            assert not ok and reply["code"] == code, (op, reply)
        # what was there is still readable, by the library and by the operator's command
        ok, reply = _ask(session, "get", trial_id=tid)
        assert ok and reply["record"]["state"] == "running", reply
    time.sleep(0.2)
    assert (cluster.rows("SELECT * FROM trials"), cluster.rows("SELECT * FROM studies")) == before
    out = cluster.cli("trials", "list", "--connect", cluster.endpoint)
    assert out.returncode == 0 and tid in out.stdout, out.stderr
    assert cluster.broker.poll() is None
