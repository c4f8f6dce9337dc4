"""The broker's dispatch and lease state machine, without Zenoh or SQLite: events in, instructions out."""
from __future__ import annotations

import itertools

import pytest

from simreal.broker.dispatch import Dispatch
from simreal.broker.events import Log, Persist, PersistStudy, Reply, Request, Tick, WorkerAlive, WorkerGone
from simreal.protocol.messages import REQUESTS, validate

SPEC = {"bounds": {"x1": [0.0, 1.0]}, "task": {"function": "forrester"}}


class Harness:
    """Drives a Dispatch with validated requests and a clock that the test steps."""

    def __init__(self, **kwargs) -> None:
        self.d = Dispatch(**kwargs)
        self.now = 1000.0
        self.handles = itertools.count(1)
        self.out: list = []

    def req(self, op: str, **fields):
        body = validate(REQUESTS[op], {"v": 1, **fields}, op)
        handle = next(self.handles)
        self.out = self.d.handle(Request(op, body, handle, self.now))
        self._no_internal_errors()
        return handle, self.reply(handle)

    def _no_internal_errors(self) -> None:
        # Dispatch turns its own exceptions into "internal" replies so the broker survives them: none may occur
        assert not [i for i in self.out if isinstance(i, Reply) and i.body.get("code") == "internal"], self.out

    def reply(self, handle: int) -> dict | None:
        return next((i.body for i in self.out if isinstance(i, Reply) and i.handle == handle), None)

    def event(self, event) -> list:
        self.out = self.d.handle(event)
        self._no_internal_errors()
        return self.out

    def tick(self, dt: float) -> list:
        self.now += dt
        return self.event(Tick(self.now))

    def logs(self, kind: str) -> list[Log]:
        return [i for i in self.out if isinstance(i, Log) and i.kind == kind]

    def study(self) -> None:
        self.req("create_study", study="s", spec=SPEC)

    def submit(self, tid: str, fidelity: str = "sim", priority: int = 0, x: float = 0.5) -> dict:
        return self.req("submit", study="s", fidelity=fidelity, params={"x1": x}, trial_id=tid, priority=priority)[1]

    def pull(self, worker: str, fidelity: str = "sim", wait: float = 0.0):
        return self.req("next", worker=worker, fidelity=fidelity, wait=wait)

    def result(self, worker: str, tid: str, attempt: int, cost: float = 1.0) -> dict:
        return self.req("result", worker=worker, trial_id=tid, attempt=attempt, cost=cost, costs=[cost])[1]


@pytest.fixture
def h() -> Harness:
    harness = Harness(lease=3.0, max_attempts=3)
    harness.study()
    return harness


def test_oldest_first_within_a_priority_and_higher_priority_first(h):
    for tid, prio in (("a", 0), ("b", 0), ("c", 5), ("d", 0)):
        h.submit(tid, priority=prio)
        h.now += 1.0
    # distinct workers: a worker that pulls again gives its previous trial up
    order = [h.pull(f"w{i}")[1]["assignment"]["trial_id"] for i in range(4)]
    assert order == ["c", "a", "b", "d"]


def test_a_submission_is_persisted_in_the_same_step_that_acknowledges_it(h):
    h.submit("t1")
    kinds = [type(i) for i in h.out]
    assert Persist in kinds and Reply in kinds
    assert kinds.index(Persist) < kinds.index(Reply)
    assert h.logs("submitted")


def test_a_held_pull_is_answered_by_the_next_submission(h):
    handle, reply = h.pull("w", wait=1.0)
    assert reply is None  # held
    h.submit("t1")
    assert h.reply(handle)["assignment"]["trial_id"] == "t1"
    assert h.reply(handle)["assignment"]["attempt"] == 1
    assert h.reply(handle)["assignment"]["task"] == {"function": "forrester"}


def test_a_held_pull_expires_with_no_assignment(h):
    handle, _ = h.pull("w", wait=1.0)
    h.tick(0.5)
    assert h.reply(handle) is None
    h.tick(0.6)
    assert h.reply(handle) == {"ok": True, "assignment": None}


def test_lease_expiry_requeues_a_sim_trial_up_to_the_bound_then_fails_it(h):
    h.submit("t1")
    for attempt in (1, 2, 3):
        assignment = h.pull(f"w{attempt}")[1]["assignment"]
        assert assignment["attempt"] == attempt
        h.tick(2.9)
        assert h.d.trials["t1"].state == "running"
        h.tick(0.2)
        assert h.logs("lease_expired")
    trial = h.d.trials["t1"]
    assert trial.state == "failed"
    assert len(trial.reasons) == 3 and all("lease expired" in r for r in trial.reasons)
    assert [a["outcome"].startswith("lost") for a in trial.attempts] == [True, True, True]


def test_heartbeats_extend_the_lease_and_a_non_holder_is_told_to_cancel(h):
    h.submit("t1")
    h.pull("w")
    for _ in range(5):
        h.tick(2.0)
        _, reply = h.req("heartbeat", worker="w", fidelity="sim", trial_id="t1", attempt=1, progress=0.5)
        assert reply == {"ok": True, "cancel": False}
    assert h.d.trials["t1"].state == "running"
    _, reply = h.req("heartbeat", worker="other", fidelity="sim", trial_id="t1", attempt=1)
    assert reply["cancel"] is True


def test_a_gone_sim_worker_has_its_trial_requeued_at_once(h):
    h.submit("t1")
    h.pull("w")
    h.event(WorkerAlive("sim", "w", h.now))
    h.event(WorkerGone("sim", "w", h.now + 0.4))
    assert h.d.trials["t1"].state == "queued"
    assert [log.detail["reason"] for log in h.logs("requeued")] == [
        "worker w is gone (liveliness token deleted)"]
    assert h.pull("w2")[1]["assignment"]["attempt"] == 2


def test_a_real_trial_whose_worker_is_gone_becomes_interrupted_after_the_grace_not_requeued(h):
    h.req("hello", worker="robot", fidelity="real")
    h.submit("r1", fidelity="real")
    h.pull("robot", fidelity="real")
    h.event(WorkerGone("real", "robot", h.now))
    assert h.d.trials["r1"].state == "running"  # a DELETE is only a hint
    h.tick(1.1)
    trial = h.d.trials["r1"]
    assert trial.state == "interrupted"
    assert not h.logs("requeued")
    h.tick(10.0)
    assert h.d.trials["r1"].state == "interrupted"  # never re-run by itself


def test_a_real_trial_is_retried_or_abandoned_only_by_the_operator(h):
    h.submit("r1", fidelity="real")
    h.pull("robot", fidelity="real")
    h.tick(3.1)
    assert h.d.trials["r1"].state == "interrupted"
    _, reply = h.req("retry", trial_id="r1")
    assert reply == {"ok": True, "state": "queued"}
    assert h.pull("robot", fidelity="real")[1]["assignment"]["attempt"] == 2
    h.result("robot", "r1", 2)
    assert h.d.trials["r1"].state == "done"
    _, reply = h.req("retry", trial_id="r1")
    assert reply["ok"] is False and reply["code"] == "invalid_state"
    h.submit("r2", fidelity="real")
    _, reply = h.req("abandon", trial_id="r2")
    assert reply["ok"] and h.d.trials["r2"].state == "abandoned"
    assert h.pull("robot", fidelity="real")[1]["assignment"] is None


def test_the_first_result_wins_and_copies_are_acknowledged_and_ignored(h):
    h.submit("t1")
    h.pull("w")
    assert h.result("w", "t1", 1, cost=2.0) == {"ok": True, "recorded": True, "state": "done"}
    assert h.result("w", "t1", 1, cost=3.0) == {"ok": True, "recorded": False, "state": "done"}
    assert not [i for i in h.out if isinstance(i, Persist)]
    assert h.d.trials["t1"].cost == 2.0


def test_a_result_from_a_worker_that_does_not_hold_the_lease_is_refused_and_changes_nothing(h):
    h.submit("t1")
    h.pull("w1")
    h.tick(3.1)  # requeued
    h.pull("w2")  # attempt 2 leased to w2
    reply = h.result("w1", "t1", 1)
    assert reply["ok"] is False and reply["code"] == "conflict" and "w2" in reply["error"]
    assert not [i for i in h.out if isinstance(i, (Persist, PersistStudy))]
    reply = h.result("intruder", "t1", 2)
    assert reply["code"] == "conflict"
    assert h.d.trials["t1"].state == "running"


def test_a_late_result_of_a_lost_attempt_is_accepted_while_the_trial_waits_in_the_queue(h):
    h.submit("t1")
    h.pull("w1")
    h.tick(3.1)
    assert h.d.trials["t1"].state == "queued"
    assert h.result("w1", "t1", 1)["recorded"] is True
    assert h.d.trials["t1"].state == "done"
    assert h.pull("w2")[1]["assignment"] is None


def test_a_worker_that_pulls_again_has_given_its_trial_up(h):
    h.submit("t1")
    h.pull("w")
    h.submit("t2")
    assignment = h.pull("w")[1]["assignment"]
    assert assignment["trial_id"] == "t1" and assignment["attempt"] == 2
    assert h.logs("requeued")


def test_worker_failures_requeue_a_sim_trial_then_fail_it_with_all_reasons(h):
    h.submit("t1")
    for attempt in (1, 2, 3):
        h.pull(f"w{attempt}")
        _, reply = h.req("failure", worker=f"w{attempt}", trial_id="t1", attempt=attempt, reason=f"boom {attempt}")
        assert reply["ok"]
    trial = h.d.trials["t1"]
    assert trial.state == "failed"
    assert trial.reasons == [f"attempt {i} on w{i}: boom {i}" for i in (1, 2, 3)]


def test_an_interrupted_real_trial_reported_by_its_worker(h):
    h.submit("r1", fidelity="real")
    h.pull("robot", fidelity="real")
    h.req("failure", worker="robot", trial_id="r1", attempt=1, reason="fell", interrupted=True)
    assert h.d.trials["r1"].state == "interrupted"


def test_a_second_robot_worker_is_refused_with_the_first_ones_name(h):
    _, reply = h.req("hello", worker="robot-a", fidelity="real", host="pc1", pid=11)
    assert reply["ok"]
    h.event(WorkerAlive("real", "robot-a", h.now))
    _, reply = h.req("hello", worker="robot-b", fidelity="real")
    assert reply["ok"] is False and reply["code"] == "refused" and "robot-a" in reply["error"]
    _, reply = h.pull("robot-b", fidelity="real")
    assert reply["code"] == "refused"
    h.event(WorkerGone("real", "robot-a", h.now))
    _, reply = h.req("hello", worker="robot-b", fidelity="real")
    assert reply["ok"]


def test_submission_errors_name_the_problem_and_persist_nothing(h):
    cases = [
        (dict(study="nope", fidelity="sim", params={"x1": 0.5}, trial_id="a"), "unknown_study"),
        (dict(study="s", fidelity="sim", params={"x2": 0.5}, trial_id="a"), "invalid"),
        (dict(study="s", fidelity="sim", params={"x1": 1.5}, trial_id="a"), "invalid"),
    ]
    for fields, code in cases:
        _, reply = h.req("submit", **fields)
        assert reply["ok"] is False and reply["code"] == code
        assert not [i for i in h.out if isinstance(i, Persist)]
    _, reply = h.req("submit", study="nope", fidelity="sim", params={"x1": 0.5}, trial_id="a")
    # a typo or a study no optimizer has created yet: the error says which studies there are and what creates one
    assert "unknown study 'nope' at this broker (its studies: s); `simreal optimize STUDY`" in reply["error"], reply
    assert h.submit("a")["existing"] is False
    assert h.submit("a")["existing"] is True  # resubmission after a lost reply
    reply = h.submit("a", x=0.25)
    assert reply["code"] == "conflict"


def test_create_study_is_idempotent_for_the_same_spec_and_refuses_another(h):
    _, reply = h.req("create_study", study="s", spec=SPEC)
    assert reply == {"ok": True, "created": False}
    _, reply = h.req("create_study", study="s", spec={"bounds": {"x1": [0.0, 2.0]}})
    assert reply["code"] == "conflict"


def test_wait_and_finished_long_polls_are_answered_when_a_trial_finishes(h):
    h.submit("t1")
    wait_handle, reply = h.req("wait", trial_id="t1", wait=2.0)
    assert reply is None
    fin_handle, reply = h.req("finished", study="s", after=0, wait=2.0)
    assert reply is None
    h.pull("w")
    h.result("w", "t1", 1)
    assert h.reply(wait_handle)["record"]["state"] == "done"
    records = h.reply(fin_handle)["records"]
    assert [r["trial_id"] for r in records] == ["t1"] and records[0]["finish_seq"] == 1
    _, reply = h.req("finished", study="s", after=1, wait=0.0)
    assert reply["records"] == []


def test_status_counts_trials_per_study_and_state_and_shows_the_current_trial(h):
    h.submit("t1")
    h.submit("t2")
    h.req("hello", worker="w", fidelity="sim")
    h.pull("w")
    _, status = h.req("status")
    assert status["counts"] == {"s": {"running": 1, "queued": 1}}
    assert [(w["name"], w["current"], w["alive"]) for w in status["workers"]] == [("w", "t1", True)]
    h.req("heartbeat", worker="w", fidelity="sim", trial_id="t1", attempt=1, progress=0.5, message="repeat 2 of 4")
    _, status = h.req("status")
    assert [(w["progress"], w["message"]) for w in status["workers"]] == [(0.5, "repeat 2 of 4")]
    h.result("w", "t1", 1)
    _, status = h.req("status")
    # idle again: no progress of a trial it no longer runs (`status --json` showed 0.5 and the old message)
    assert [(w["current"], w["progress"], w["message"]) for w in status["workers"]] == [(None, None, None)]


def test_restore_gives_running_trials_a_fresh_lease_and_requeues_nothing():
    h = Harness(lease=3.0)
    h.study()
    h.submit("t1")
    h.submit("t2")
    h.pull("w")
    studies = dict(h.d.studies)

    def copies():
        return [type(t)(**{**t.__dict__, "attempts": [dict(a) for a in t.attempts]}) for t in h.d.trials.values()]

    trials = copies()
    restored = Harness(lease=3.0)
    restored.d.load(studies, trials, restored.now)
    assert restored.d.trials["t1"].state == "running"
    # the fresh lease is the lease plus 2 s for the workers to reconnect: the old deadline is not kept
    restored.tick(4.9)
    assert restored.d.trials["t1"].state == "running" and not restored.logs("lease_expired")
    assert restored.result("w", "t1", 1)["recorded"] is True  # the worker re-delivers after a restart
    assert restored.pull("w2")[1]["assignment"]["trial_id"] == "t2"
    silent = Harness(lease=3.0)  # a worker that never comes back: the fresh lease expires as any other
    silent.d.load(studies, copies(), silent.now)
    silent.tick(5.1)
    assert silent.logs("lease_expired") and silent.d.trials["t1"].state == "queued"


def test_long_gone_workers_are_forgotten_but_present_ones_kept(h):
    h.req("hello", worker="old", fidelity="sim")
    h.event(WorkerAlive("sim", "live", h.now))
    h.event(WorkerAlive("sim", "old", h.now))
    h.event(WorkerGone("sim", "old", h.now))
    h.tick(590.0)
    assert set(h.d.workers) == {"old", "live"}
    h.tick(15.0)
    assert set(h.d.workers) == {"live"}


def test_a_gone_workers_held_pull_is_answered_empty_and_gets_no_trial(h):
    handle, _ = h.pull("w", wait=5.0)
    h.event(WorkerGone("sim", "w", h.now))
    assert h.reply(handle) == {"ok": True, "assignment": None}
    h.submit("t1")
    assert h.d.trials["t1"].state == "queued"


def test_an_internal_error_is_answered_not_raised(h, monkeypatch, caplog):
    def broken(*args):
        raise RuntimeError("bug")
    monkeypatch.setattr(h.d, "_op_status", broken)
    out = h.d.handle(Request("status", {}, 99, h.now))
    assert out == [Reply(99, {"ok": False, "code": "internal", "error": "internal error: RuntimeError('bug')"})]
    assert "internal error" in caplog.text


def test_a_late_result_of_a_failed_trials_last_attempt_is_recorded_as_done():
    h = Harness(lease=3.0, max_attempts=1)
    h.study()
    h.submit("t1")
    h.submit("t2")
    h.pull("w1")
    h.tick(3.1)  # heartbeats came late: the lease expired and the only attempt failed
    assert h.d.trials["t1"].state == "failed"
    reply = h.req("result", worker="intruder", trial_id="t1", attempt=1, cost=5.0, costs=[5.0])[1]
    assert reply["ok"] is False and reply["code"] == "conflict"  # not an attempt of this trial
    assert h.result("w1", "t1", 1, cost=2.0) == {"ok": True, "recorded": True, "state": "done"}
    trial = h.d.trials["t1"]
    assert (trial.state, trial.cost, trial.finish_seq) == ("done", 2.0, 2)
    assert trial.attempts[0]["outcome"] == "done" and "lease expired" in trial.reasons[0]
    assert [i.row["state"] for i in h.out if isinstance(i, Persist)] == ["done"]
    assert h.result("w1", "t1", 1, cost=3.0) == {"ok": True, "recorded": False, "state": "done"}  # a copy
    assert h.d.trials["t1"].cost == 2.0


def test_a_late_result_of_an_interrupted_real_trials_last_attempt_is_recorded_as_done(h):
    """README: a late result is still recorded if no other attempt has the trial - for a real trial
    `interrupted` as for a sim one `failed`; a result of an earlier attempt of it is not."""
    h.submit("r1", fidelity="real")
    h.pull("robot", fidelity="real")
    h.tick(3.1)  # the robot's heartbeats came late: its lease expired, the trial is interrupted
    assert h.d.trials["r1"].state == "interrupted"
    h.req("retry", trial_id="r1")
    assert h.pull("robot", fidelity="real")[1]["assignment"]["attempt"] == 2
    h.tick(3.1)  # late again: interrupted a second time, attempt 2 its last
    trial = h.d.trials["r1"]
    assert (trial.state, trial.finish_seq, len(trial.attempts)) == ("interrupted", 2, 2)
    reply = h.req("result", worker="intruder", trial_id="r1", attempt=2, cost=5.0, costs=[5.0])[1]
    assert reply["ok"] is False and reply["code"] == "conflict"  # not an attempt of this trial
    assert h.result("robot", "r1", 1, cost=4.0) == {"ok": True, "recorded": False, "state": "interrupted"}
    assert not [i for i in h.out if isinstance(i, Persist)]  # an earlier attempt's result changes nothing
    assert h.result("robot", "r1", 2, cost=2.0) == {"ok": True, "recorded": True, "state": "done"}
    trial = h.d.trials["r1"]
    assert (trial.state, trial.cost, trial.costs, trial.finish_seq) == ("done", 2.0, [2.0], 3)
    assert [a["outcome"] for a in trial.attempts][1] == "done" and trial.attempts[0]["outcome"].startswith("lost")
    assert [r.split(": ", 1)[1] for r in trial.reasons] == ["lease expired (no heartbeat from robot)"] * 2
    assert [i.row["state"] for i in h.out if isinstance(i, Persist)] == ["done"] and h.logs("done")
    _, reply = h.req("finished", study="s", after=2, wait=0.0)
    assert [(r["trial_id"], r["state"], r["cost"]) for r in reply["records"]] == [("r1", "done", 2.0)]  # told
    assert h.result("robot", "r1", 2, cost=3.0) == {"ok": True, "recorded": False, "state": "done"}  # a copy
    assert h.d.trials["r1"].cost == 2.0


def test_a_late_result_of_an_earlier_attempt_of_a_failed_trial_is_not_recorded(h):
    h.submit("t1")
    for attempt in (1, 2, 3):
        h.pull(f"w{attempt}")
        h.tick(3.1)
    assert h.d.trials["t1"].state == "failed"
    assert h.result("w1", "t1", 1) == {"ok": True, "recorded": False, "state": "failed"}
    assert h.result("w3", "t1", 3)["recorded"] is True


def test_a_released_attempt_is_requeued_without_counting_against_the_attempts():
    h = Harness(lease=3.0, max_attempts=1)
    h.study()
    h.submit("t1")
    h.pull("w1")
    _, reply = h.req("release", worker="w1", trial_id="t1", attempt=1, reason="stopped before it started")
    assert reply == {"ok": True, "recorded": True, "state": "queued"}
    trial = h.d.trials["t1"]
    assert trial.state == "queued" and trial.attempts[0]["outcome"] == "released: stopped before it started"
    assert not trial.reasons and h.d.workers["w1"].current is None and "t1" not in h.d.leases
    assert [i.row["state"] for i in h.out if isinstance(i, Persist)] == ["queued"] and h.logs("released")
    # the released attempt never ran: a result claiming it is refused, and a copy of the release changes nothing
    assert h.result("w1", "t1", 1)["code"] == "conflict"
    _, reply = h.req("release", worker="w1", trial_id="t1", attempt=1, reason="again")
    assert reply == {"ok": True, "recorded": False, "state": "queued"}
    assert not [i for i in h.out if isinstance(i, Persist)]
    assert h.pull("w2")[1]["assignment"]["attempt"] == 2  # max_attempts=1, yet leased again
    h.tick(3.1)
    assert h.d.trials["t1"].state == "failed"  # the one attempt that ran is the one allowed


def test_only_the_lease_holder_can_release_and_a_real_trial_is_requeued_not_interrupted(h):
    h.req("hello", worker="robot", fidelity="real")
    h.submit("r1", fidelity="real")
    h.pull("robot", fidelity="real")
    for worker, attempt in (("other", 1), ("robot", 2)):
        _, reply = h.req("release", worker=worker, trial_id="r1", attempt=attempt, reason="x")
        assert reply == {"ok": True, "recorded": False, "state": "running"}
    _, reply = h.req("release", worker="ghost", trial_id="nope", attempt=1, reason="x")
    assert reply["code"] == "unknown_trial"
    assert h.pull("robot-2", fidelity="real")[1]["code"] == "refused"  # the slot stays robot's
    _, reply = h.req("release", worker="robot", trial_id="r1", attempt=1, reason="stopped by the operator")
    assert reply["recorded"] is True and h.d.trials["r1"].state == "queued"
    assignment = h.pull("robot", fidelity="real")[1]["assignment"]
    assert (assignment["trial_id"], assignment["attempt"]) == ("r1", 2)
    h.result("robot", "r1", 2)
    assert h.d.trials["r1"].state == "done"


def test_trials_pages_by_a_cursor_so_a_state_change_between_pages_skips_nothing(h):
    for k in range(1, 6):
        h.submit(f"t{k}")
    _, first = h.req("trials", study="s", state="queued", limit=2)
    assert [r["trial_id"] for r in first["records"]] == ["t1", "t2"] and first["more"]
    h.pull("w")  # t1 leaves the queued state: an offset of 2 would now start at t4 and skip t3
    _, second = h.req("trials", study="s", state="queued", after=first["next"], limit=2)
    assert [r["trial_id"] for r in second["records"]] == ["t3", "t4"] and second["more"]
    _, last = h.req("trials", study="s", state="queued", after=second["next"], limit=2)
    assert [r["trial_id"] for r in last["records"]] == ["t5"] and not last["more"]
    _, empty = h.req("trials", study="s", after=last["next"])
    assert empty["records"] == [] and not empty["more"] and empty["next"] == last["next"]


def test_pages_of_large_records_stay_under_the_payload_limit_and_the_cursor_loses_none(h):
    # Before, a page was capped by count alone: 200 records with a 60 KiB meta each made a 12 MiB reply,
    # refused as too large, and neither the CLI nor the daemon could ask for a smaller page.
    from simreal.protocol.messages import MAX_PAYLOAD, encode

    for k in range(30):
        h.req("submit", study="s", fidelity="sim", params={"x1": 0.5}, trial_id=f"t{k}", meta={"blob": "x" * 60_000})
    seen, after = [], 0
    while True:
        _, page = h.req("trials", study="s", after=after, limit=200)
        assert len(encode({"v": 1, **page})) < MAX_PAYLOAD and page["records"]
        seen += [r["trial_id"] for r in page["records"]]
        if not page["more"]:
            break
        after = page["next"]
    assert seen == [f"t{k}" for k in range(30)]
    for k in range(30):
        h.pull("w")
        h.result("w", f"t{k}", 1)
    _, done = h.req("finished", study="s")
    assert len(encode({"v": 1, **done})) < MAX_PAYLOAD and done["more"] and 0 < len(done["records"]) < 30


def test_finished_since_a_time_gives_only_the_trials_finished_after_it_also_when_held(h):
    for tid in ("t1", "t2", "t3", "t4"):
        h.submit(tid)
    h.pull("w")
    h.result("w", "t1", 1)  # finished at 1000
    h.now += 10.0
    h.pull("w")
    h.result("w", "t2", 1)  # finished at 1010
    _, reply = h.req("finished", study="s", after=0, since=1005.0, wait=0.0)
    assert [r["trial_id"] for r in reply["records"]] == ["t2"]
    _, reply = h.req("finished", study="s", after=0, since=None, wait=0.0)
    assert [r["trial_id"] for r in reply["records"]] == ["t1", "t2"]
    handle, reply = h.req("finished", study="s", after=0, since=h.now + 5.0, wait=30.0)
    assert reply is None  # held: nothing finished after `since` yet
    h.pull("w")
    h.result("w", "t3", 1)  # finished before `since`: the held poll waits on
    assert h.reply(handle) is None
    h.now += 10.0
    h.pull("w")
    h.result("w", "t4", 1)
    assert [r["trial_id"] for r in h.reply(handle)["records"]] == ["t4"]


def test_a_study_created_again_with_another_spec_is_refused_with_what_differs(h):
    from simreal.broker.dispatch import spec_differences

    _, reply = h.req("create_study", study="s", spec={**SPEC, "task": {"sequence": {"forward_s": 2}}})
    assert reply["ok"] is False and reply["code"] == "conflict", reply
    assert "study 's' exists with a different spec (" in reply["error"], reply
    assert "task.sequence.forward_s not set on the ledger, 2 here" in reply["error"], reply
    many = spec_differences({"a": 1, "b": {"c": 2}}, {"a": 2, "b": {"c": 3, "d": 4}, "e": 5}, most=2)
    assert many == 'a 1 on the ledger, 2 here; b.c 2 on the ledger, 3 here; ...', many
    assert spec_differences({"a": 1}, {"a": 1.0}) == "the same keys, other types"
