"""The broker state machine's vocabulary: events in, instructions out, and the state it keeps. No I/O."""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

MAX_PAGE = 500


# ---------------------------------------------------------------- events
@dataclass(frozen=True)
class Request:
    """An RPC request (already validated by the protocol) whose reply goes to `handle`."""
    op: str
    body: dict
    handle: int
    now: float


@dataclass(frozen=True)
class WorkerAlive:
    fidelity: str
    worker: str
    now: float


@dataclass(frozen=True)
class WorkerGone:
    fidelity: str
    worker: str
    now: float


@dataclass(frozen=True)
class Tick:
    now: float


Event = Request | WorkerAlive | WorkerGone | Tick


# ---------------------------------------------------------------- instructions
@dataclass(frozen=True)
class Persist:
    row: dict  # the trial's full record, to upsert


@dataclass(frozen=True)
class PersistStudy:
    name: str
    spec: dict
    created: float


@dataclass(frozen=True)
class Log:
    trial_id: str | None
    kind: str
    detail: dict
    time: float


@dataclass(frozen=True)
class Reply:
    handle: int
    body: dict  # {"ok": True, ...} or {"ok": False, "code": ..., "error": ...}


Instruction = Persist | PersistStudy | Log | Reply


def error_reply(handle: int, code: str, text: str) -> Reply:
    return Reply(handle, {"ok": False, "code": code, "error": text})


# ---------------------------------------------------------------- state
@dataclass
class Trial:
    trial_id: str
    study: str
    fidelity: str
    params: dict[str, float]
    repeats: int
    seed: int
    priority: int
    state: str
    created: float
    seq: int  # submission order: oldest first within a priority
    attempts: list[dict[str, Any]] = field(default_factory=list)
    cost: float | None = None
    costs: list[float] | None = None
    fell: bool | None = None
    components: dict[str, float] | None = None
    reasons: list[str] = field(default_factory=list)
    finished: float | None = None
    finish_seq: int = 0
    duration: float | None = None
    meta: dict[str, Any] = field(default_factory=dict)  # the submitter's notes (the daemon's decision)

    def record(self) -> dict[str, Any]:
        return {k: v for k, v in self.__dict__.items() if k != "seq"} | {"attempts": [dict(a) for a in self.attempts],
                                                                       "reasons": list(self.reasons)}


@dataclass
class Lease:
    worker: str
    attempt: int
    deadline: float
    token_gone: bool = False  # the holder's liveliness token went: a real trial's lease ends after the grace


@dataclass
class Worker:
    name: str
    fidelity: str
    alive: bool = False  # holds a liveliness token (as last seen by the broker)
    last_seen: float = 0.0
    current: str | None = None
    progress: float = 0.0
    message: str | None = None
    host: str | None = None
    pid: int | None = None
    tasks: list[str] | None = None  # the task descriptors of its last hello or pull (None: any)
    # why it does not pull, from its last hello ("waiting for the robot on ..."); a pull clears it
    note: str | None = None


@dataclass
class Pending:
    """A held long-poll: a pull, a wait for one trial, or a wait for a study's next finishes."""
    handle: int
    deadline: float
    worker: str | None = None
    tasks: list[str] | None = None  # a pull's task descriptors (None: any)
    trial_id: str | None = None
    study: str | None = None
    after: int = 0
    since: float | None = None
