"""A study resumed overnight says how long it has been under way, not only how long this daemon process has
run: `elapsed_s` used to restart from zero with every `simreal optimize`, so a result.json written after a
resume claimed a 10-minute study that had started the evening before.

In-process, with a stand-in for the broker client (no Zenoh).
"""
from __future__ import annotations

import time

from ledger_stand_in import LedgerStandIn
from simreal.cli.progress import one_line, render
from simreal.optimizer.daemon import OptimizerDaemon
from simreal.protocol.records import TrialRecord
from simreal.studies import load_study


def _done(trial_id: str, x1: float, created: float, seq: int) -> TrialRecord:
    return TrialRecord(trial_id=trial_id, study="forrester", fidelity="sim", params={"x1": x1}, repeats=1, seed=seq,
                       priority=0, state="done", attempts=[], cost=3.0, costs=[3.0], fell=False, components=None,
                       reasons=[], created=created, finished=created + 1.0, finish_seq=seq,
                       meta={"delta_h": 0.1, "free": True, "stop_value": 0.1})


def test_a_resumed_study_counts_from_its_first_trial_and_a_new_one_from_its_start() -> None:
    now = time.time()
    records = [_done("later", 0.6, now - 1800.0, 2), _done("first", 0.2, now - 3600.0, 1)]
    resumed = OptimizerDaemon(load_study("forrester"), LedgerStandIn(records))
    resumed.rebuild()
    snap = resumed.snapshot(workers=[])
    assert 3599.0 <= snap.study_elapsed_s <= 3600.0 + (time.time() - now) + 1.0  # the earliest trial, not the last
    assert snap.elapsed_s < 60.0  # this process's own time stays as it was
    assert resumed.result(snap)["study_elapsed_s"] >= 3599.0
    assert "(study 1:00:0" in render(snap) and "resumed" in one_line(snap)

    fresh = OptimizerDaemon(load_study("forrester"), LedgerStandIn([]))
    fresh.rebuild()
    snap = fresh.snapshot(workers=[])
    assert snap.study_elapsed_s is None
    assert fresh.result(snap)["study_elapsed_s"] == round(snap.elapsed_s, 3)
    assert "resumed" not in render(snap) and "resumed" not in one_line(snap)
