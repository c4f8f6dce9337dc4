"""Dispatch without Zenoh or SQLite: a pull's `tasks` get it only trials of those tasks, in priority and FIFO
order among them; the others stay queued for a worker that can run them."""
from __future__ import annotations

import itertools
from typing import Any

import pytest

from simreal.broker.dispatch import Dispatch
from simreal.broker.events import Instruction, Reply, Request, Tick
from simreal.protocol.messages import REQUESTS, validate

GAIT = {"bounds": {"step": [0.0, 1.0]}, "task": {"kind": "gait", "scenario": "flat"}}
FORRESTER = {"bounds": {"x1": [0.0, 1.0]}, "task": {"kind": "function", "function": "forrester"}}
ANY = {"bounds": {"x1": [0.0, 1.0]}, "task": {}}
FUNCTION_WORKER = ["function:forrester"]


class Pulls:
    """A Dispatch with a gait, a forrester and a kind-less study, driven by validated requests."""

    def __init__(self) -> None:
        self.d = Dispatch(lease=3.0, max_attempts=3)
        self.now = 1000.0
        self.handles = itertools.count(1)
        self.out: list[Instruction] = []
        for name, spec in (("walk", GAIT), ("forr", FORRESTER), ("old", ANY)):
            self.req("create_study", study=name, spec=spec)

    def send(self, op: str, **fields: Any) -> int:
        handle = next(self.handles)
        self.out = self.d.handle(Request(op, validate(REQUESTS[op], {"v": 1, **fields}, op), handle, self.now))
        assert not [i for i in self.out if isinstance(i, Reply) and i.body.get("code") == "internal"], self.out
        return handle

    def reply(self, handle: int) -> dict | None:
        return next((i.body for i in self.out if isinstance(i, Reply) and i.handle == handle), None)

    def req(self, op: str, **fields: Any) -> dict | None:
        return self.reply(self.send(op, **fields))

    def submit(self, tid: str, study: str, priority: int = 0, fidelity: str = "sim") -> None:
        params = {"step": 0.5} if study == "walk" else {"x1": 0.5}
        assert self.req("submit", study=study, fidelity=fidelity, params=params, trial_id=tid, priority=priority)["ok"]
        self.now += 1.0

    def pulled(self, worker: str, tasks: list[str] | None, fidelity: str = "sim") -> str | None:
        assignment = self.req("next", worker=worker, fidelity=fidelity, tasks=tasks)["assignment"]
        return None if assignment is None else assignment["trial_id"]


@pytest.fixture
def pulls() -> Pulls:
    return Pulls()


def test_a_function_worker_gets_only_its_functions_trials_in_priority_then_fifo_order(pulls):
    for tid, study, prio in (("g1", "walk", 9), ("f1", "forr", 0), ("f2", "forr", 5), ("g2", "walk", 0),
                             ("f3", "forr", 0)):
        pulls.submit(tid, study, prio)
    # distinct names: a worker that pulls again gives its previous trial up
    assert [pulls.pulled(f"fn{i}", FUNCTION_WORKER) for i in range(4)] == ["f2", "f1", "f3", None]
    assert {t: pulls.d.trials[t].state for t in ("g1", "g2")} == {"g1": "queued", "g2": "queued"}
    assert [pulls.pulled(f"sim{i}", ["gait"]) for i in range(3)] == ["g1", "g2", None]


def test_a_pull_without_tasks_takes_any_trial_and_a_kindless_study_goes_to_any_worker(pulls):
    for tid, study in (("f1", "forr"), ("g1", "walk"), ("o1", "old"), ("o2", "old")):
        pulls.submit(tid, study)
    assert pulls.pulled("old-client", None) == "f1"  # an older worker: the oldest queued, whatever its task
    assert pulls.pulled("sim", ["gait"]) == "g1"
    assert pulls.pulled("fn", FUNCTION_WORKER) == "o1"  # a task of no kind: as before descriptors
    assert pulls.pulled("sim2", ["gait"]) == "o2"


def test_a_held_pull_wakes_only_for_a_trial_it_can_run(pulls):
    sim = pulls.send("next", worker="sim", fidelity="sim", wait=5.0, tasks=["gait"])
    fn = pulls.send("next", worker="fn", fidelity="sim", wait=5.0, tasks=FUNCTION_WORKER)
    pulls.submit("f1", "forr")  # the gait pull is older, but it cannot run this: the function pull gets it
    assert pulls.reply(sim) is None and pulls.reply(fn)["assignment"]["trial_id"] == "f1"
    pulls.submit("f2", "forr")
    assert pulls.reply(sim) is None and pulls.d.trials["f2"].state == "queued"  # waits for a function worker
    pulls.submit("g1", "walk")
    assert pulls.reply(sim)["assignment"]["trial_id"] == "g1"
    assert pulls.pulled("fn2", FUNCTION_WORKER) == "f2"


def test_a_requeued_trial_goes_back_to_a_worker_of_its_task(pulls):
    pulls.submit("f1", "forr")
    assert pulls.pulled("fn", FUNCTION_WORKER) == "f1"
    sim = pulls.send("next", worker="sim", fidelity="sim", wait=10.0, tasks=["gait"])
    pulls.now += 3.5
    pulls.out = pulls.d.handle(Tick(pulls.now))  # f1's lease expires: queued again, not for the gait pull
    assert pulls.d.trials["f1"].state == "queued" and pulls.reply(sim) is None
    assert pulls.pulled("fn", FUNCTION_WORKER) == "f1" and pulls.d.trials["f1"].attempts[-1]["attempt"] == 2


def test_status_shows_what_each_worker_takes_and_restore_keeps_the_queues_apart(pulls):
    assert pulls.req("hello", worker="sim", fidelity="sim", tasks=["gait"])["ok"]
    pulls.req("next", worker="old-client", fidelity="sim")
    assert {w["name"]: w["tasks"] for w in pulls.req("status")["workers"]} == {"sim": ["gait"], "old-client": None}
    pulls.submit("f1", "forr")
    pulls.submit("g1", "walk")
    pulls.d.restore(dict(pulls.d.studies), list(pulls.d.trials.values()), pulls.now)
    assert pulls.pulled("sim", ["gait"]) == "g1" and pulls.pulled("fn", FUNCTION_WORKER) == "f1"
