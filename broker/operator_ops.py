"""The broker state machine's reading and operator requests (get, wait, trials, finished, status,
retry, abandon), as a base class of `Dispatch`: same state, same events-in, instructions-out rule."""
from __future__ import annotations

import json
from typing import TYPE_CHECKING

from simreal.broker.events import MAX_PAGE, Pending, Reply, Trial, error_reply
from simreal.protocol.messages import FINISHED_STATES

# A page's records as JSON, at most: a reply must stay under the protocol's 1 MiB (MAX_PAYLOAD), and a record's
# meta alone may hold 64 KiB, so 200 such records would not fit. At least one record goes out per page.
PAGE_BYTES = 512 * 1024


def _page(trials: list[Trial]) -> tuple[list[Trial], list[dict]]:
    """The first of `trials` whose records fit in PAGE_BYTES (at least one), and those records."""
    page: list[Trial] = []
    records: list[dict] = []
    size = 0
    for trial in trials:
        record = trial.record()
        size += len(json.dumps(record, default=str))
        if records and size > PAGE_BYTES:
            break
        page.append(trial)
        records.append(record)
    return page, records


if TYPE_CHECKING:
    from simreal.broker.dispatch import Dispatch


class OperatorOps:
    """Requests that read the state, and the operator's retry and abandon. Mixed into `Dispatch`."""

    # ------------------------------------------------------------ reading
    def _known(self: "Dispatch", trial_id: str, handle: int) -> Trial | None:
        trial = self.trials.get(trial_id)
        if trial is None:
            self._emit(error_reply(handle, "unknown_trial", f"unknown trial {trial_id!r}"))
        return trial

    def _op_get(self: "Dispatch", body: dict, handle: int, now: float) -> None:
        if trial := self._known(body["trial_id"], handle):
            self._emit(Reply(handle, {"ok": True, "record": trial.record()}))

    def _op_wait(self: "Dispatch", body: dict, handle: int, now: float) -> None:
        trial = self._known(body["trial_id"], handle)
        if trial is None:
            return
        if trial.state in FINISHED_STATES or body["wait"] <= 0:
            self._emit(Reply(handle, {"ok": True, "record": trial.record()}))
        else:
            self._waits.setdefault(trial.trial_id, []).append(Pending(handle, now + body["wait"]))

    def _op_trials(self: "Dispatch", body: dict, handle: int, now: float) -> None:
        pool = self.by_study.get(body["study"], []) if body["study"] else self.trials.values()
        # a cursor on the submission order, not an offset: a trial that changes state between two pages
        # would shift an offset's window and be skipped or listed twice
        chosen = [t for t in pool if t.seq > body["after"] and (body["state"] is None or t.state == body["state"])]
        page, records = _page(chosen[:body["limit"]])
        self._emit(Reply(handle, {"ok": True, "records": records, "more": len(chosen) > len(page),
                                  "next": page[-1].seq if page else body["after"]}))

    def _op_finished(self: "Dispatch", body: dict, handle: int, now: float) -> None:
        if body["study"] not in self.studies:
            self._emit(error_reply(handle, "unknown_study", f"unknown study {body['study']!r}"))
            return
        since = body["since"]
        found = sorted((t for t in self.by_study.get(body["study"], [])
                        if t.state in FINISHED_STATES and t.finish_seq > body["after"]
                        and (since is None or t.finished > since)), key=lambda t: t.finish_seq)
        if found or body["wait"] <= 0:
            page, records = _page(found[:MAX_PAGE])
            self._emit(Reply(handle, {"ok": True, "records": records, "more": len(found) > len(page)}))
        else:
            self._study_waits.setdefault(body["study"], []).append(
                Pending(handle, now + body["wait"], study=body["study"], after=body["after"], since=since))

    def _op_status(self: "Dispatch", body: dict, handle: int, now: float) -> None:
        counts: dict[str, dict[str, int]] = {}
        for trial in self.trials.values():
            per = counts.setdefault(trial.study, {})
            per[trial.state] = per.get(trial.state, 0) + 1
        workers = [{"name": w.name, "fidelity": w.fidelity, "alive": self._present(w.name, now), "current": w.current,
                    # an idle worker has no progress: its last trial's stayed behind in the record
                    "progress": w.progress if w.current else None, "message": w.message if w.current else None,
                    "host": w.host, "pid": w.pid, "tasks": w.tasks, "note": w.note,
                    "last_seen_s": round(now - w.last_seen, 3) if w.last_seen else None}
                   for w in sorted(self.workers.values(), key=lambda w: w.name)]
        self._emit(Reply(handle, {"ok": True, "workers": workers, "counts": counts, "robot": self.real_holder,
                                  "studies": sorted(self.studies), "lease": self.lease_s}))

    # ------------------------------------------------------------ operator
    def _op_retry(self: "Dispatch", body: dict, handle: int, now: float) -> None:
        trial = self._known(body["trial_id"], handle)
        if trial is None:
            return
        if trial.state not in ("interrupted", "failed", "abandoned"):
            self._emit(error_reply(handle, "invalid_state", f"trial {trial.trial_id!r} is {trial.state}; only "
                                                       f"interrupted, failed or abandoned trials can be retried"))
            return
        trial.state, trial.finished = "queued", None
        self._persist(trial)
        self._log(trial.trial_id, "retried", now, attempt=len(trial.attempts))
        self._emit(Reply(handle, {"ok": True, "state": "queued"}))
        self._push(trial)
        self._dispatch(trial.fidelity, now)

    def _op_abandon(self: "Dispatch", body: dict, handle: int, now: float) -> None:
        trial = self._known(body["trial_id"], handle)
        if trial is None:
            return
        if trial.state in ("done", "abandoned"):
            self._emit(error_reply(handle, "invalid_state", f"trial {trial.trial_id!r} is {trial.state}; "
                                                       f"it cannot be abandoned"))
            return
        reason = body["reason"] or "abandoned by the operator"
        if trial.state == "running":
            self._close_attempt(trial, len(trial.attempts), "abandoned", now)
        trial.reasons.append(reason)
        self._finish(trial, "abandoned", now)
        self._emit(Reply(handle, {"ok": True, "state": "abandoned"}))
