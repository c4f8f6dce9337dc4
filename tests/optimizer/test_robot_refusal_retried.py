"""A real trial the robot worker refused (outside its limits) keeps a ball around its gains out of the real asks;
retried by the operator (limits widened, `simreal trials retry`), it is walked, and its gains are no longer kept
out. Before, the live daemon kept the ball for ever while a daemon rebuilt from the same ledger (where the trial
is done) had none: the two made different decisions from the same state, and the live one kept the robot away
from gains it had walked.

In-process, with a stand-in for the broker client (no Zenoh).
"""
from __future__ import annotations

from dataclasses import replace

from ledger_stand_in import LedgerStandIn
from simreal.optimizer.daemon import OptimizerDaemon
from simreal.protocol.records import REFUSED_PREFIX, TrialRecord
from simreal.studies import load_study


def _refused(trial_id: str, x1: float, seq: int) -> TrialRecord:
    return TrialRecord(trial_id=trial_id, study="forrester", fidelity="real", params={"x1": x1}, repeats=1, seed=seq,
                       priority=0, state="failed", attempts=[], cost=None, costs=None, fell=None, components=None,
                       reasons=[f"attempt 1 on robot: {REFUSED_PREFIX}x1 = {x1} outside this robot's limit"],
                       created=float(seq), finished=float(seq) + 0.5, finish_seq=seq,
                       meta={"delta_h": 0.1, "free": True, "stop_value": 0.1})


def test_a_robot_refusal_the_operator_retried_is_no_longer_kept_out_and_a_restart_agrees() -> None:
    study = load_study("forrester")
    refused = _refused("walk-1", 0.9, 1)
    ledger = LedgerStandIn([refused])
    daemon = OptimizerDaemon(study, ledger)
    daemon.rebuild()
    assert len(daemon.opt.refused) == 1  # kept out while refused

    ledger.records = [replace(refused, state="queued", reasons=[])]  # `simreal trials retry walk-1`
    daemon.take_in_flight()
    assert "walk-1" in daemon._pending and not daemon.opt.refused

    done = replace(refused, state="done", cost=-1.5, costs=[-1.5], fell=False, reasons=[], finish_seq=2)
    ledger.records = [done]
    daemon.handle_finished(done)
    restarted = OptimizerDaemon(study, ledger)
    restarted.rebuild()
    assert len(daemon.opt.told) == len(restarted.opt.told) == 1
    assert [r.tolist() for r in daemon.opt.refused] == [r.tolist() for r in restarted.opt.refused] == []

    refused_again = replace(refused, trial_id="walk-2", finish_seq=3)  # refused, retried, refused again
    ledger.records = [done, refused_again]
    daemon.handle_finished(refused_again)
    daemon.take_in_flight()
    daemon.handle_finished(replace(refused_again, finish_seq=4))
    restarted = OptimizerDaemon(study, ledger)
    restarted.rebuild()
    assert len(daemon.opt.refused) == len(restarted.opt.refused) == 1
