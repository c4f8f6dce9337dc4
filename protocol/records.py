"""TrialRecord: the ledger's view of one trial, as the client library returns it. No I/O."""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from simreal.protocol.messages import FINISHED_STATES

# A worker's failure reason that starts so means the worker refused the trial's parameters before anything
# ran (the robot worker: outside the study's bounds or its own limits); the broker files it as
# "attempt N on WORKER: <reason>".
REFUSED_PREFIX = "refused: "


@dataclass(frozen=True)
class TrialRecord:
    """One trial. `attempts` is a list of {worker, attempt, started, ended, outcome}; `reasons` lists why
    attempts failed or were requeued; `finish_seq` orders finishes (the cursor of `Client.results`)."""

    trial_id: str
    study: str
    fidelity: str
    params: dict[str, float]
    repeats: int
    seed: int
    priority: int
    state: str
    attempts: list[dict[str, Any]]
    cost: float | None
    costs: list[float] | None
    fell: bool | None
    components: dict[str, float] | None
    reasons: list[str]
    created: float
    finished: float | None
    finish_seq: int = 0
    duration: float | None = None
    meta: dict[str, Any] | None = None  # the submitter's notes, e.g. the optimizer's decision

    @property
    def refused_by_worker(self) -> bool:
        """Failed because its last attempt's worker refused the parameters (nothing ran)."""
        return self.state == "failed" and bool(self.reasons) and \
            self.reasons[-1].split(": ", 1)[-1].startswith(REFUSED_PREFIX)

    @property
    def is_finished(self) -> bool:
        return self.state in FINISHED_STATES

    def to_dict(self) -> dict[str, Any]:
        return {name: getattr(self, name) for name in self.__dataclass_fields__}

    @classmethod
    def from_dict(cls, data: dict[str, Any]) -> "TrialRecord":
        known = {k: v for k, v in data.items() if k in cls.__dataclass_fields__}
        return cls(**known)


RECORD_FIELDS = tuple(TrialRecord.__dataclass_fields__)
