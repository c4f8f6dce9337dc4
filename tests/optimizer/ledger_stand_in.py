"""A stand-in for the broker client's ledger reads, for daemon tests that run in-process (no Zenoh)."""
from __future__ import annotations

from simreal.protocol.records import TrialRecord


class LedgerStandIn:
    """The calls `OptimizerDaemon.rebuild` and `take_in_flight` make, over a list of records a test may change."""

    def __init__(self, records: list[TrialRecord]) -> None:
        self.records = records

    def create_study(self, name: str, spec: dict) -> bool:
        return False

    def trials(self, study: str | None = None, state: str | None = None) -> list[TrialRecord]:
        return [r for r in self.records if state in (None, r.state)]
