"""Over a real Zenoh session, a broker with a gait and a forrester study: a function worker takes only the forrester
trials while the gait trial stays queued (before, a worker took any trial and failed those it could not run); a
pull with tasks=["gait"] gets the gait trial, one without `tasks` gets anything, a malformed `tasks` is refused."""
from __future__ import annotations

import time

import msgpack
import pytest
import zenoh

from simreal.broker.processes import stop, wait_workers
from simreal.broker.zconfig import client_config
from simreal.protocol.messages import decode_reply

pytestmark = pytest.mark.slow

GAIT = {"bounds": {"step": [0.0, 1.0]}, "task": {"kind": "gait", "scenario": "flat"}}
FORRESTER = {"bounds": {"x1": [0.0, 1.0]}, "task": {"kind": "function", "function": "forrester"}}


def _pull(session: zenoh.Session, **fields) -> tuple[bool, dict]:
    replies = list(session.get("simreal/rpc/next", payload=msgpack.packb({"v": 1, **fields}), timeout=10.0))
    assert len(replies) == 1, f"{len(replies)} replies"
    reply = replies[0]
    return (True, decode_reply(reply.ok.payload.to_bytes())) if reply.ok is not None else (
        False, decode_reply(reply.err.payload.to_bytes()))


def test_a_function_worker_takes_only_forrester_trials_and_the_gait_trial_waits(cluster):
    cluster.start_broker()
    worker = cluster.worker("--name", "fn")  # forrester, sim
    with cluster.client() as c:
        c.create_study("walk", GAIT)
        c.create_study("forr", FORRESTER)
        wait_workers(c, 1, fidelity="sim")
        gait = c.submit("walk", "sim", {"step": 0.5}, priority=5)  # first in line, and of a higher priority
        forrester = [c.submit("forr", "sim", {"x1": x}) for x in (0.1, 0.5, 0.9)]
        for tid in forrester:
            record = c.wait(tid, timeout=20)
            assert record.state == "done" and len(record.attempts) == 1, (record, cluster.logs_text())
        time.sleep(0.3)  # the worker pulls on meanwhile
        record = c.get(gait)
        assert record.state == "queued" and record.attempts == [], record  # never handed to the function worker
        assert [(w["name"], w["tasks"]) for w in c.status()["workers"]] == [("fn", ["function:forrester"])]
        stop([worker])
        late = c.submit("forr", "sim", {"x1": 0.3})
    with zenoh.open(client_config(cluster.endpoint)) as session:
        ok, reply = _pull(session, worker="robot-like", fidelity="sim", tasks=["gait"])
        assert ok and reply["assignment"]["trial_id"] == gait, reply
        assert reply["assignment"]["task"] == GAIT["task"]
        ok, reply = _pull(session, worker="old-client", fidelity="sim")  # no `tasks`: any trial, as before
        assert ok and reply["assignment"]["trial_id"] == late, reply
        for tasks, text in (("gait", "next.tasks: expected a list of task descriptors, got str"),
                            ([], "next.tasks: expected 1 to 16 task descriptors, got 0"),
                            (["gait\n"], "next.tasks[0]: 'gait\\n' is not a task descriptor")):
            ok, reply = _pull(session, worker="bad", fidelity="sim", tasks=tasks)
            assert not ok and reply["code"] == "invalid" and text in reply["error"], (tasks, reply)
    assert "failed" not in cluster.logs_text().lower(), cluster.logs_text()
