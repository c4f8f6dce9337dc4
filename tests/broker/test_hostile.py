"""Malformed and hostile messages: each gets an error reply, the ledger is unchanged, no process dies."""
from __future__ import annotations

import math
import os
import time

import msgpack
import pytest
import zenoh

from broker_cluster import STUDY
from simreal.broker.processes import wait_workers
from simreal.broker.zconfig import client_config
from simreal.protocol.messages import decode_reply

pytestmark = pytest.mark.slow


def _ask(session: zenoh.Session, key: str, payload: bytes) -> dict:
    replies = list(session.get(key, payload=payload, timeout=5.0))
    assert len(replies) == 1, f"{key}: {len(replies)} replies"
    reply = replies[0]
    assert reply.err is not None, f"{key}: expected an error reply, got {reply.ok.payload.to_bytes()!r}"
    return decode_reply(reply.err.payload.to_bytes())


def _snapshot(cluster) -> tuple:
    return (cluster.rows("SELECT * FROM trials ORDER BY seq"), cluster.rows("SELECT * FROM studies"),
            cluster.rows("SELECT seq, kind, trial_id FROM events ORDER BY seq"))


def test_hostile_messages_get_error_replies_and_change_nothing(cluster):
    cluster.start_broker("--lease", "3")
    holder = cluster.worker("--delay", "60")
    with cluster.client() as c:
        c.create_study("s", STUDY)
        wait_workers(c, 1)
        tid = c.submit("s", "sim", {"x1": 0.5})
        deadline = time.monotonic() + 10
        while c.get(tid).state != "running":
            assert time.monotonic() < deadline
            time.sleep(0.01)
        worker = c.get(tid).attempts[0]["worker"]
        queued = c.submit("s", "sim", {"x1": 0.25})  # stays queued: the only worker is busy
    time.sleep(0.2)
    before = _snapshot(cluster)

    def pack(**fields) -> bytes:
        return msgpack.packb({"v": 1, **fields})

    result = dict(worker="intruder", trial_id=tid, attempt=1, cost=1.0, costs=[1.0])
    cases = [
        ("simreal/rpc/submit", os.urandom(64), "invalid", "not valid msgpack"),
        ("simreal/rpc/submit", b"\xc1\xc1\xc1", "invalid", "not valid msgpack"),
        ("simreal/rpc/submit", msgpack.packb({"v": 99, "study": "s"}), "invalid", "schema version 99"),
        ("simreal/rpc/submit", pack(study="s", fidelity="sim", trial_id="x"), "invalid", "missing required field"),
        ("simreal/rpc/submit", b"\x00" * (10 << 20), "invalid", "exceeds the 1048576-byte limit"),
        ("simreal/rpc/result", pack(**{**result, "cost": math.nan}), "invalid", "not finite"),
        ("simreal/rpc/result", pack(**{**result, "cost": math.inf}), "invalid", "not finite"),
        ("simreal/rpc/result", pack(**{**result, "costs": [math.nan]}), "invalid", "not finite"),
        ("simreal/rpc/result", pack(**{**result, "cost": 1e20}), "invalid", "1e+20 is outside [-1e+15, 1e+15]"),
        ("simreal/rpc/submit", pack(study="ghost", fidelity="sim", params={"x1": 0.5}, trial_id="g"),
         "unknown_study", "unknown study 'ghost'"),
        ("simreal/rpc/result", pack(**{**result, "trial_id": "ghost"}), "unknown_trial", "unknown trial 'ghost'"),
        ("simreal/rpc/result", pack(**result), "conflict", f"leased to {worker}"),
        ("simreal/rpc/result", pack(**{**result, "trial_id": queued}), "conflict", "not leased to it"),
        ("simreal/rpc/failure", pack(worker="intruder", trial_id=tid, attempt=1, reason="x"), "conflict", "leased"),
        ("simreal/rpc/retry", pack(trial_id=tid), "invalid_state", "running"),
        ("simreal/rpc/launch_missiles", pack(), "invalid", "unknown request"),
        ("simreal/rpc/submit", pack(study="s", fidelity="sim", params={"x1": 0.5}, trial_id="t", extra=1),
         "invalid", "unknown field(s) extra"),
    ]
    with zenoh.open(client_config(cluster.endpoint)) as session:
        for key, payload, code, text in cases:
            reply = _ask(session, key, payload)
            assert reply["ok"] is False and reply["code"] == code and text in reply["error"], (key, reply)
    assert _snapshot(cluster) == before
    assert cluster.broker.poll() is None and holder.poll() is None
    with cluster.client() as c:  # still serving
        assert c.get(tid).state == "running"
        assert c.status()["counts"]["s"] == {"running": 1, "queued": 1}
    log = next(cluster.tmp.glob("*broker.log")).read_text()
    assert "refused a request" in log


def _with_raw(fields: dict, key: str, raw: bytes) -> bytes:
    """msgpack of `fields` plus `key` whose value is the bytes `raw` as given (packb would refuse some)."""
    packer = msgpack.Packer()
    return (packer.pack_map_header(len(fields) + 2) + packer.pack("v") + packer.pack(1)
            + b"".join(packer.pack(k) + packer.pack(v) for k, v in fields.items()) + packer.pack(key) + raw)


def test_free_form_maps_that_are_not_json_data_are_refused_and_the_broker_keeps_serving(cluster):
    # Each of these once reached json.dumps in the ledger, raised there and ended the broker's loop.
    cluster.start_broker()
    with cluster.client() as c:
        c.create_study("s", STUDY)
    before = _snapshot(cluster)
    submit = dict(study="s", fidelity="sim", params={"x1": 0.5}, trial_id="evil")
    hostile = [msgpack.packb({"x": b"\x00"}), msgpack.packb({"t": msgpack.Timestamp(0)}),
               msgpack.packb({"e": msgpack.ExtType(3, b"x")}), msgpack.packb({"a": [{b"k": 1}]}),
               b"\x81\xa1a" * 1000 + b"\xc0", msgpack.packb({"blob": "x" * 100_000})]
    with zenoh.open(client_config(cluster.endpoint)) as session:
        for raw in hostile:
            reply = _ask(session, "simreal/rpc/submit", _with_raw(submit, "meta", raw))
            assert reply["code"] == "invalid" and "submit.meta" in reply["error"], reply
            assert cluster.broker.poll() is None
        spec = _with_raw({"study": "t"}, "spec", msgpack.packb({"bounds": {"x1": [0, 1]}, "task": {"f": b"x"}}))
        reply = _ask(session, "simreal/rpc/create_study", spec)
        assert reply["code"] == "invalid" and "create_study.spec.task.f" in reply["error"], reply
    assert _snapshot(cluster) == before
    assert cluster.broker.poll() is None
    with cluster.client() as c:  # still serving, and a normal submit is committed
        tid = c.submit("s", "sim", {"x1": 0.5}, meta={"note": "fine", "inf": math.inf})
        assert c.get(tid).state == "queued" and c.get(tid).meta["inf"] == math.inf
    assert cluster.rows("SELECT trial_id FROM trials") == [(tid,)]
