"""The worker loop when the broker refuses a result as too large: the attempt's failure says why."""
from __future__ import annotations

import threading

from simreal.broker.link import BrokerError
from simreal.broker.worker_loop import _Worker


def test_a_result_refused_as_too_large_is_reported_as_the_attempts_failure() -> None:
    worker = _Worker("sim", lambda ctx: {}, None, None, "w", None, threading.Event(), 0.5, 1.0)
    sent: list[tuple[str, dict]] = []

    def call(op: str, fields: dict, hold: float = 0.0) -> dict:
        sent.append((op, fields))
        if op == "result":
            raise BrokerError("too_large", "trial 't' would have a record of 2000000 bytes")
        return {"ok": True, "recorded": True}

    worker._call = call  # type: ignore[method-assign] - no session: the broker's answers are given here
    worker._deliver("result", {"worker": "w", "trial_id": "t", "attempt": 2, "cost": 1.0, "costs": [1.0] * 10,
                               "fell": False, "components": {}, "duration": 1.0})
    assert [op for op, _ in sent] == ["result", "failure"]
    failure = sent[1][1]
    assert failure == {"worker": "w", "trial_id": "t", "attempt": 2, "interrupted": False,
                       "reason": "the broker refused the result: trial 't' would have a record of 2000000 bytes"}


def test_other_refusals_of_a_result_are_not_turned_into_failures() -> None:
    worker = _Worker("sim", lambda ctx: {}, None, None, "w", None, threading.Event(), 0.5, 1.0)
    sent: list[str] = []

    def call(op: str, fields: dict, hold: float = 0.0) -> dict:
        sent.append(op)
        raise BrokerError("conflict", "trial 't' is leased to x")

    worker._call = call  # type: ignore[method-assign]
    worker._deliver("result", {"worker": "w", "trial_id": "t", "attempt": 1, "cost": 1.0, "costs": [1.0]})
    assert sent == ["result"]  # another attempt holds the trial: its failure is not this worker's to report
