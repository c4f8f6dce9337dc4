"""A daemon (re)started on a ledger that holds an interrupted real trial says so in its log: the robot gets no
trial until an operator runs `simreal trials retry|abandon ID`, and a restarted daemon (by hand, or by
`simreal optimize` itself after the broker came back) used to say nothing of it — the study waited silently.

In-process, with a stand-in for the broker client (no Zenoh).
"""
from __future__ import annotations

import logging

from ledger_stand_in import LedgerStandIn
from simreal.optimizer.daemon import OptimizerDaemon
from simreal.protocol.records import TrialRecord
from simreal.studies import load_study


def _record(trial_id: str, fidelity: str, state: str, x1: float, seq: int, cost: float | None = None) -> TrialRecord:
    return TrialRecord(trial_id=trial_id, study="forrester", fidelity=fidelity, params={"x1": x1}, repeats=1, seed=seq,
                       priority=0, state=state, attempts=[], cost=cost, costs=None if cost is None else [cost],
                       fell=None if cost is None else False, components=None,
                       reasons=[] if state == "done" else ["attempt 1 on robot: stopped by SIGINT"],
                       created=float(seq), finished=float(seq) + 0.5, finish_seq=seq,
                       meta={"delta_h": 0.1, "free": True, "stop_value": 0.1})


def test_a_restarted_daemon_names_the_interrupted_trial_it_waits_for(caplog) -> None:
    records = [_record("sim-done", "sim", "done", 0.2, 1, cost=3.0),
               _record("walk-stopped", "real", "interrupted", 0.7, 2)]
    daemon = OptimizerDaemon(load_study("forrester"), LedgerStandIn(records))
    with caplog.at_level(logging.WARNING, logger="simreal.optimizer.daemon"):
        daemon.rebuild()
    assert "walk-stopped" in daemon._pending  # the robot's slot stays taken: nothing re-runs it
    said = [r.getMessage() for r in caplog.records if "walk-stopped" in r.getMessage()]
    assert said and "simreal trials retry|abandon walk-stopped" in said[0], caplog.text
