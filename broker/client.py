"""The client library of the optimizer and the operator commands. No caller writes Zenoh code.

    with Client(connect=None, zenoh_config=None, timeout=5.0) as c:
        c.create_study(name, spec); tid = c.submit(study, fidelity, params, ...)
        c.wait(tid); for record in c.results(study): ...
        page = c.finished(study, after=cursor, wait=1.0)    # cursor = the last record's finish_seq

Every call is one query to the broker, retried until `timeout` when no reply comes (a broker restart):
submissions are idempotent because the trial id is chosen here, before the first try. A call returns
only after the broker committed its effect to the ledger. Long waits (`wait`, `results`) are long-polls
that the broker answers as soon as a trial finishes, re-asked with a cursor so that nothing is lost or
repeated across a broker restart.
"""
from __future__ import annotations

import time
import uuid
from typing import Any, Iterator

from simreal.broker.link import BrokerError, BrokerUnavailable, call, open_session
from simreal.protocol.records import TrialRecord

HOLD = 2.0  # seconds the broker may hold one long-poll

__all__ = ["Client", "TrialRecord", "BrokerError", "BrokerUnavailable"]


class Client:
    def __init__(self, connect: str | list[str] | None = None, zenoh_config: str | None = None,
                 timeout: float = 5.0) -> None:
        self.timeout = timeout
        self._session = open_session(connect, zenoh_config, time.monotonic() + timeout)

    def close(self) -> None:
        if self._session is not None:
            self._session.close()
            self._session = None

    def __enter__(self) -> "Client":
        return self

    def __exit__(self, *exc: Any) -> None:
        self.close()

    def _call(self, op: str, timeout: float | None = None, hold: float = 0.0, **fields: Any) -> dict:
        if self._session is None:
            raise RuntimeError("the client is closed")
        return call(self._session, op, fields, self.timeout if timeout is None else timeout, hold)

    # ------------------------------------------------------------ studies and trials
    def create_study(self, name: str, spec: dict) -> bool:
        """Create a study; True if new, False if it existed with this spec; BrokerError if it differs."""
        return bool(self._call("create_study", study=name, spec=_plain(spec))["created"])

    def submit(self, study: str, fidelity: str, params: dict[str, float], repeats: int = 1, seed: int = 0,
               priority: int = 0, trial_id: str | None = None, meta: dict | None = None) -> str:
        """Queue a trial; it is committed to the ledger when this returns its id."""
        trial_id = trial_id or uuid.uuid4().hex[:20]
        reply = self._call("submit", study=study, fidelity=fidelity,
                           params={k: float(v) for k, v in params.items()}, repeats=int(repeats), seed=int(seed),
                           priority=int(priority), trial_id=trial_id, meta=_plain(meta or {}))
        return str(reply["trial_id"])

    def get(self, trial_id: str) -> TrialRecord:
        return TrialRecord.from_dict(self._call("get", trial_id=trial_id)["record"])

    def trials(self, study: str | None = None, state: str | None = None) -> list[TrialRecord]:
        """Trials from the ledger in submission order, fetched in pages."""
        records: list[TrialRecord] = []
        after = 0  # the broker's cursor on the submission order
        while True:
            reply = self._call("trials", study=study, state=state, after=after, limit=200)
            records += [TrialRecord.from_dict(r) for r in reply["records"]]
            if not reply.get("more") or not reply["records"]:
                return records
            after = int(reply["next"])

    def wait(self, trial_id: str, timeout: float | None = None) -> TrialRecord:
        """Block until the trial is done, failed, interrupted or abandoned (TimeoutError after `timeout`)."""
        deadline = None if timeout is None else time.monotonic() + timeout
        while True:
            hold = HOLD if deadline is None else max(0.0, min(HOLD, deadline - time.monotonic()))
            record = TrialRecord.from_dict(self._call("wait", hold=hold, trial_id=trial_id, wait=hold)["record"])
            if record.is_finished:
                return record
            if deadline is not None and time.monotonic() >= deadline:
                raise TimeoutError(f"trial {trial_id} is still {record.state} after {timeout} s")

    def finished(self, study: str, after: int = 0, since: float | None = None,
                 wait: float = 0.0) -> list[TrialRecord]:
        """One page (≤ 500, ≤ 512 KiB) of the study's trials that finished after cursor `after` (a `finish_seq`)
        and after wall time `since`, oldest finish first; waits up to `wait` seconds for the first."""
        deadline = time.monotonic() + max(0.0, wait)
        while True:
            hold = min(30.0, max(0.0, deadline - time.monotonic()))
            reply = self._call("finished", hold=hold, study=study, after=int(after), since=since, wait=hold)
            if reply["records"] or time.monotonic() >= deadline:
                return [TrialRecord.from_dict(r) for r in reply["records"]]

    def results(self, study: str, since: float | None = None, timeout: float | None = None) -> Iterator[TrialRecord]:
        """Finished trials of `study` in the order they finished (those finished after wall time `since`,
        or all), then each new one as it finishes; stops after `timeout` seconds without one (None:
        never). A trial retried after `interrupted` appears again when it finishes again."""
        after = 0
        quiet_since = time.monotonic()
        while True:
            records = self.finished(study, after=after, since=since, wait=HOLD)
            for record in records:
                after = max(after, record.finish_seq)
                quiet_since = time.monotonic()
                yield record
            if timeout is not None and not records and time.monotonic() - quiet_since >= timeout:
                return

    # ------------------------------------------------------------ operator
    def status(self) -> dict:
        reply = self._call("status")
        return {k: v for k, v in reply.items() if k not in ("ok", "v")}

    def studies(self) -> list[str]:
        """The names of the broker's studies, sorted."""
        return sorted(self.status().get("studies", []))

    def retry(self, trial_id: str) -> None:
        """Queue an interrupted, failed or abandoned trial again (attempt + 1)."""
        self._call("retry", trial_id=trial_id)

    def abandon(self, trial_id: str, reason: str | None = None) -> None:
        self._call("abandon", trial_id=trial_id, reason=reason)


def _plain(value: Any) -> Any:
    """Tuples to lists (msgpack and the ledger's JSON both see lists), recursively."""
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    return value
