"""The broker's step (server.py `_step`) when a ledger write fails: the event that cannot be persisted is
refused, the rest of its group commit is committed and answered, and the state matches the ledger again."""
from __future__ import annotations

import sqlite3

import pytest

from simreal.broker.events import Request, Tick, WorkerAlive
from simreal.broker.ledger import Ledger, read_ledger
from simreal.broker.server import Broker
from simreal.protocol.messages import REQUESTS, validate

SPEC = {"bounds": {"x1": [0.0, 1.0]}, "task": {}}


class Shell:
    """A Broker without Zenoh: `_step` is driven directly, replies and dropped queries are recorded."""

    def __init__(self, path: str) -> None:
        self.broker = Broker(path, config=None)  # type: ignore[arg-type] - no session is opened here
        self.ledger = Ledger(path)
        self.path = path
        self.replies: dict[int, dict] = {}
        self.dropped: list[int] = []
        self.broker._reply = lambda handle, body: self.replies.__setitem__(handle, body)  # type: ignore[method-assign]
        self.broker._drop = self.dropped.append  # type: ignore[method-assign]
        self.now = 1000.0
        self.handle = 0

    def request(self, op: str, *, raw: dict | None = None, **fields) -> Request:
        body = validate(REQUESTS[op], {"v": 1, **fields}, op) | (raw or {})  # raw: past the validation
        self.handle += 1
        return Request(op, body, self.handle, self.now)

    def step(self, *events) -> None:
        self.broker._step(self.ledger, list(events))

    def close(self) -> None:
        self.ledger.close()


@pytest.fixture
def shell(tmp_path):
    s = Shell(str(tmp_path / "ledger.sqlite"))
    s.step(s.request("create_study", study="s", spec=SPEC))
    yield s
    s.close()


def _submit(shell: Shell, tid: str, **raw) -> Request:
    return shell.request("submit", study="s", fidelity="sim", params={"x1": 0.5}, trial_id=tid, raw=raw or None)


def test_an_event_that_cannot_be_persisted_is_refused_and_the_rest_of_its_batch_is_committed(shell):
    shell.step(WorkerAlive("sim", "w", shell.now))
    pull = shell.request("next", worker="w", fidelity="sim", wait=5.0)
    shell.step(pull)
    assert pull.handle not in shell.replies  # held
    first = _submit(shell, "first")
    bad = _submit(shell, "bad", meta={"x": b"\x00"})  # not persistable: json.dumps raises TypeError
    good = _submit(shell, "good")
    status = shell.request("status")
    shell.step(first, bad, good, status)

    assert shell.replies[bad.handle]["ok"] is False and shell.replies[bad.handle]["code"] == "invalid"
    assert "cannot be stored" in shell.replies[bad.handle]["error"]
    assert shell.replies[good.handle] == {"ok": True, "trial_id": "good", "existing": False}
    # `first` went to the held pull before `bad` came; that stands
    assert shell.replies[pull.handle]["assignment"]["trial_id"] == "first"
    assert shell.replies[status.handle]["counts"] == {"s": {"running": 1, "queued": 1}}
    _, trials = read_ledger(shell.path)
    assert [(t.trial_id, t.state) for t in trials] == [("first", "running"), ("good", "queued")]
    d = shell.broker.dispatch
    assert set(d.trials) == {"first", "good"} and set(d.leases) == {"first"}
    assert shell.ledger.events(trial_id="bad") == []

    # the state goes on from what the ledger holds: the next pull gets `good`, and `bad` is unknown
    shell.step(shell.request("result", worker="w", trial_id="first", attempt=1, cost=1.0, costs=[1.0]))
    pull2 = shell.request("next", worker="w", fidelity="sim")
    get_bad = shell.request("get", trial_id="bad")
    shell.step(pull2, get_bad)
    assert shell.replies[pull2.handle]["assignment"]["trial_id"] == "good"
    assert shell.replies[get_bad.handle]["code"] == "unknown_trial"


def test_replies_that_a_refused_event_made_to_other_requests_are_withdrawn(shell):
    shell.step(WorkerAlive("sim", "w", shell.now))
    pull = shell.request("next", worker="w", fidelity="sim", wait=5.0)
    shell.step(pull)
    bad = _submit(shell, "bad", meta={"x": b"\x00"})  # its lease to the held pull is rolled back with it
    shell.step(bad)
    assert shell.replies[bad.handle]["code"] == "invalid"
    assert pull.handle not in shell.replies and shell.dropped == [pull.handle]  # the worker just pulls again
    d = shell.broker.dispatch
    assert d.trials == {} and d.leases == {} and d.workers["w"].current is None
    pull2 = shell.request("next", worker="w", fidelity="sim")
    shell.step(pull2, _submit(shell, "good"))
    assert shell.replies[pull2.handle] == {"ok": True, "assignment": None}
    assert [t.trial_id for t in read_ledger(shell.path)[1]] == ["good"]


def test_a_failed_commit_answers_the_whole_batch_with_errors_and_rebuilds_the_state(shell, monkeypatch):
    shell.step(_submit(shell, "kept"))
    commit = shell.ledger.commit

    def broken() -> None:
        raise sqlite3.OperationalError("disk I/O error")

    monkeypatch.setattr(shell.ledger, "commit", broken)
    lost, pull = _submit(shell, "lost"), shell.request("next", worker="w", fidelity="sim")
    held = shell.request("next", worker="robot", fidelity="real", wait=5.0)
    shell.step(lost, pull, held)
    assert shell.replies[lost.handle]["code"] == "internal" and "disk I/O error" in shell.replies[lost.handle]["error"]
    assert shell.replies[pull.handle]["code"] == "internal" and shell.replies[held.handle]["code"] == "internal"
    d = shell.broker.dispatch
    assert set(d.trials) == {"kept"} and d.trials["kept"].state == "queued" and d.leases == {}
    assert d._pulls == {"sim": [], "real": []}  # answered: no trial may go to it later

    monkeypatch.setattr(shell.ledger, "commit", commit)
    pull2 = shell.request("next", worker="w", fidelity="sim")
    shell.step(pull2)
    assert shell.replies[pull2.handle]["assignment"] == {**shell.replies[pull2.handle]["assignment"],
                                                         "trial_id": "kept", "attempt": 1}
    assert [(t.trial_id, t.state) for t in read_ledger(shell.path)[1]] == [("kept", "running")]


def test_a_rebuild_after_a_refused_event_keeps_the_deadlines_of_the_leases_that_stand(shell):
    # the ledger holds no deadline: a rebuild that gave each running trial a fresh lease would keep a trial
    # whose worker is silent leased for longer after every refused event
    shell.step(WorkerAlive("sim", "w", shell.now))
    shell.step(_submit(shell, "first"))
    pull = shell.request("next", worker="w", fidelity="sim")
    shell.step(pull)
    assert shell.replies[pull.handle]["assignment"]["trial_id"] == "first"
    d = shell.broker.dispatch
    deadline = d.leases["first"].deadline
    assert deadline == pytest.approx(shell.now + 3.0)
    shell.now += 2.0
    bad = _submit(shell, "bad", meta={"x": b"\x00"})
    shell.step(bad)
    assert shell.replies[bad.handle]["code"] == "invalid"
    assert d.leases["first"].deadline == deadline and d.workers["w"].current == "first"
    shell.step(Tick(deadline + 0.1))
    assert d.trials["first"].state == "queued" and "first" not in d.leases
    assert [(t.trial_id, t.state) for t in read_ledger(shell.path)[1]] == [("first", "queued")]
