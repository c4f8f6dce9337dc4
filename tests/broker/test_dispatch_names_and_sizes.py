"""Dispatch without Zenoh or SQLite: one worker name across the two fidelities, and records too large for a reply."""
from __future__ import annotations

import itertools
from typing import Any

import pytest

from simreal.broker.dispatch import Dispatch
from simreal.broker.events import Instruction, Persist, Reply, Request, Tick, WorkerAlive, WorkerGone
from simreal.protocol.messages import MAX_PAYLOAD, MAX_RECORD, REQUESTS, encode, validate

SPEC = {"bounds": {"x1": [0.0, 1.0]}, "task": {}}


class Steps:
    """A Dispatch driven by validated requests on a clock the test moves."""

    def __init__(self) -> None:
        self.d = Dispatch(lease=3.0, max_attempts=3)
        self.now = 1000.0
        self.handles = itertools.count(1)
        self.out: list[Instruction] = []
        self.req("create_study", study="s", spec=SPEC)

    def req(self, op: str, **fields: Any) -> dict | None:
        handle = next(self.handles)
        self.out = self.d.handle(Request(op, validate(REQUESTS[op], {"v": 1, **fields}, op), handle, self.now))
        return next((i.body for i in self.out if isinstance(i, Reply) and i.handle == handle), None)

    def event(self, event: Any) -> None:
        self.out = self.d.handle(event)


@pytest.fixture
def steps() -> Steps:
    return Steps()


def test_a_sim_worker_under_the_robot_workers_name_cannot_interrupt_its_walk(steps):
    steps.event(WorkerAlive("real", "lab", steps.now))
    assert steps.req("hello", worker="lab", fidelity="real")["ok"]
    steps.req("submit", study="s", fidelity="real", params={"x1": 0.5}, trial_id="walk")
    assert steps.req("next", worker="lab", fidelity="real")["assignment"]["trial_id"] == "walk"
    # a sim worker started with the same --name: its token, hello, pull and heartbeat are all refused
    steps.event(WorkerAlive("sim", "lab", steps.now))
    for op, fields in (("hello", {}), ("next", {}), ("heartbeat", {"trial_id": "walk", "attempt": 1})):
        reply = steps.req(op, worker="lab", fidelity="sim", **fields)
        assert reply["ok"] is False and reply["code"] == "refused" and "in use by a real worker" in reply["error"]
        assert not [i for i in steps.out if isinstance(i, Persist)]
    steps.event(WorkerGone("sim", "lab", steps.now))  # the refused one stops: its token goes, not the robot's
    steps.now += 2.0
    steps.event(Tick(steps.now))
    assert steps.d.trials["walk"].state == "running" and steps.d.workers["lab"].fidelity == "real"
    assert steps.req("heartbeat", worker="lab", fidelity="real", trial_id="walk", attempt=1)["cancel"] is False
    reply = steps.req("result", worker="lab", trial_id="walk", attempt=1, cost=1.0, costs=[1.0])
    assert reply["recorded"] is True and steps.d.trials["walk"].attempts[0]["outcome"] == "done"
    status = steps.req("status")
    assert status["robot"] == "lab" and [(w["name"], w["fidelity"], w["alive"]) for w in status["workers"]] == [
        ("lab", "real", True)]


def test_a_name_goes_to_the_other_fidelity_once_its_worker_is_gone(steps):
    steps.event(WorkerAlive("sim", "w", steps.now))
    assert steps.req("next", worker="w", fidelity="sim")["ok"]
    steps.event(WorkerGone("sim", "w", steps.now))
    assert steps.req("hello", worker="w", fidelity="real")["ok"]  # a restart as the robot worker is not refused
    assert steps.d.workers["w"].fidelity == "real" and steps.d.real_holder == "w"


def _record_reply_size(steps: Steps, tid: str) -> int:
    return len(encode({"ok": True, "record": steps.d.trials[tid].record()}))


def test_a_result_that_would_make_a_record_too_large_for_a_reply_is_refused(steps):
    # meta of 9 990 floats (~90 KB as msgpack, within its 64 KiB as JSON), two failures with 10 000-character
    # reasons of 4-byte characters, then 100 000 costs: each field within its limit, the record over 1 MiB
    steps.req("submit", study="s", fidelity="sim", params={"x1": 0.5}, trial_id="big", meta={"a": [0.1] * 9990})
    for attempt in (1, 2):
        assert steps.req("next", worker="w", fidelity="sim")["assignment"]["attempt"] == attempt
        reply = steps.req("failure", worker="w", trial_id="big", attempt=attempt, reason="\U0001F600" * 10_000)
        assert reply["recorded"] is True
    assert steps.req("next", worker="w", fidelity="sim")["assignment"]["attempt"] == 3
    before = steps.d.trials["big"].record()
    reply = steps.req("result", worker="w", trial_id="big", attempt=3, cost=1.0, costs=[1.5] * 100_000)
    assert reply["ok"] is False and reply["code"] == "too_large" and "nothing was recorded" in reply["error"]
    assert [i for i in steps.out if not isinstance(i, Reply)] == []  # nothing to write
    assert steps.d.trials["big"].record() == before and steps.d.trials["big"].state == "running"
    assert _record_reply_size(steps, "big") < MAX_PAYLOAD  # still readable: get, wait, the pages
    assert steps.req("get", trial_id="big")["record"]["state"] == "running"
    # the worker reports the refusal as the attempt's failure (worker_loop): within the limit, so recorded
    reply = steps.req("failure", worker="w", trial_id="big", attempt=3, reason="the broker refused the result")
    assert reply["recorded"] is True and steps.d.trials["big"].state == "failed"
    assert _record_reply_size(steps, "big") <= MAX_RECORD + 64


def test_a_failure_that_would_make_a_record_too_large_is_refused_and_a_small_result_still_fits(steps):
    steps.req("submit", study="s", fidelity="sim", params={"x1": 0.5}, trial_id="t", meta={"a": [0.1] * 9990})
    reason = "\U0001F600" * 10_000  # 40 KB as UTF-8, kept twice: the reasons and the attempt's outcome
    refused = None
    for attempt in range(1, 20):
        steps.req("next", worker="w", fidelity="sim")
        reply = steps.req("failure", worker="w", trial_id="t", attempt=attempt, reason=reason)
        if not reply["ok"]:
            refused = attempt
            break
        if steps.d.trials["t"].state == "failed":  # the operator gives it more attempts
            steps.req("retry", trial_id="t")
    assert refused is not None and steps.out[-1].body["code"] == "too_large"
    assert _record_reply_size(steps, "t") < MAX_PAYLOAD
    reply = steps.req("result", worker="w", trial_id="t", attempt=refused, cost=2.0, costs=[2.0])
    assert reply["recorded"] is True and steps.d.trials["t"].cost == 2.0
