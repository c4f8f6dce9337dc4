"""The broker's dispatch and lease logic as a pure state machine: events in, instructions out.

No I/O and no clock: every event carries its time `now`, and the shell (`server.py`) turns the
instructions into SQLite writes (`Persist`, `PersistStudy`, `Log`, committed together) and Zenoh
replies (`Reply`, sent only after that commit). The same shape as Dask's worker state machine.
The reading and operator requests live in `operator_ops.py` (a base class over the same state).

Rules (DESIGN.md, "One trial's way" and its failure paths):
- Workers pull (`next`); the oldest queued trial of the highest priority for their fidelity, among those they
  can run, is leased to them: attempt n+1, deadline now + `lease`. A pull with nothing of that queued is held
  for up to its `wait`. What a worker can run is its pull's `tasks` (none given: any); a trial's task
  descriptor comes from its study's spec task (protocol/tasks.py), and trials of other tasks stay queued.
- A heartbeat from the lease holder extends the deadline to now + `lease`.
- A lease that expires, a liveliness DELETE of its worker, or a new pull from the same worker (a worker
  runs one trial at a time, so it has given the old one up) loses the attempt: a sim trial is requeued
  up to `max_attempts`, then `failed` with its reasons; a real trial becomes `interrupted` and waits
  for an operator's retry or abandon. A DELETE is only a hint for a real trial (REFERENCE.md §9: router
  restarts re-declare tokens): it shortens the lease to `death_grace` instead of ending it.
- A worker asked to stop while its pull was answered hands the attempt back unstarted (`release`), and a
  sim worker so hands back a simulation its stop cut short: if it holds the lease the attempt is closed
  "released: <reason>" and the trial is queued again, sim or real (nothing moved, so this is no re-run
  of an interrupted trial), and it does not count against `max_attempts`; otherwise the release changes
  nothing (recorded False).
- The first result of a trial is recorded; copies for a done or abandoned trial are acknowledged and ignored.
  A late result of a lost attempt (one that ran; a released one delivers none) is recorded while no
  other attempt holds the lease: the trial is queued again, or it is `failed` or `interrupted` and this
  was its last attempt (a result of an earlier one is acknowledged and ignored). A result from an attempt that does
  not hold the lease while another does, or that is not an attempt of the trial, is refused (conflict).
- The `real` pool takes one worker at a time; a second one is refused with the first one's name.
- A worker name is one worker's: while a worker of one fidelity is present, a worker of the other fidelity under
  its name is refused, and its liveliness token ignored.
- A result or failure that would make the trial's record too large for a reply (MAX_RECORD) is refused.
"""
from __future__ import annotations

import heapq
import json
import logging
from typing import Any

from simreal.broker.events import (
    Event, Instruction, Lease, Log, Pending, Persist, PersistStudy, Reply, Request, Tick, Trial, Worker,
    WorkerAlive, WorkerGone, error_reply,
)
from simreal.broker.operator_ops import OperatorOps
from simreal.protocol.messages import MAX_RECORD, packed_size
from simreal.protocol.tasks import can_run, task_descriptor

FORGET_WORKER_S = 600.0
QueueEntry = tuple[int, int, int, str]  # (-priority, seq, token, trial_id): a heap's first is the one to run next
log = logging.getLogger("simreal.broker.dispatch")

__all__ = ["Dispatch", "Event", "Instruction", "Log", "Persist", "PersistStudy", "Reply", "Request", "Tick", "Trial",
           "WorkerAlive", "WorkerGone"]

def _flat(spec: Any, prefix: str = "") -> dict[str, Any]:
    if not isinstance(spec, dict) or not spec:
        return {prefix: spec}
    out: dict[str, Any] = {}
    for key, value in spec.items():
        out.update(_flat(value, f"{prefix}.{key}" if prefix else str(key)))
    return out


def spec_differences(ledger: dict, asked: dict, most: int = 3) -> str:
    """What differs between the ledger's spec of a study and the one asked for, key by key ("task.sequence.forward_s
    2 on the ledger, not set here"): a refused create_study said only "a different spec", and the usual cause is a
    restart without the --set that created the study."""
    old, new = _flat(ledger), _flat(asked)
    said = [f"{key} {_said(old, key)} on the ledger, {_said(new, key)} here"
            for key in sorted(set(old) | set(new)) if old.get(key, _UNSET) != new.get(key, _UNSET)]
    return "; ".join(said[:most]) + ("; ..." if len(said) > most else "") if said else "the same keys, other types"


_UNSET = object()


def _said(flat: dict[str, Any], key: str) -> str:
    return "not set" if key not in flat else json.dumps(flat[key])[:80]


class Dispatch(OperatorOps):
    def __init__(self, lease: float = 3.0, max_attempts: int = 3, death_grace: float = 1.0,
                 presence: float = 3.0) -> None:
        self.lease_s = lease
        self.max_attempts = max_attempts
        self.death_grace = death_grace
        self.presence = presence  # a worker seen this recently counts as present without a token
        self.studies: dict[str, dict] = {}
        self.trials: dict[str, Trial] = {}
        self.by_study: dict[str, list[Trial]] = {}
        self.leases: dict[str, Lease] = {}
        self.workers: dict[str, Worker] = {}
        self.real_holder: str | None = None
        self.finish_seq = 0
        self._seq = 0
        # per fidelity, a heap per task descriptor: a pull looks at the head of each heap it can run, never at
        # the trials of other tasks queued before them
        self._queues: dict[str, dict[str | None, list[QueueEntry]]] = {"sim": {}, "real": {}}
        self._qtoken: dict[str, int] = {}
        self._pulls: dict[str, list[Pending]] = {"sim": [], "real": []}
        self._waits: dict[str, list[Pending]] = {}
        self._study_waits: dict[str, list[Pending]] = {}
        self._out: list[Instruction] = []

    # ------------------------------------------------------------ restore
    def load(self, studies: dict[str, dict], trials: list[Trial], now: float) -> None:
        """Rebuild from the ledger. Running trials keep their last attempt's worker and get a fresh
        lease (plus grace), so that workers can reconnect, heartbeat and redeliver their results."""
        self.studies = dict(studies)
        for trial in sorted(trials, key=lambda t: t.seq):
            self._add(trial)
            self.finish_seq = max(self.finish_seq, trial.finish_seq)
            if trial.state == "queued":
                self._push(trial)
            elif trial.state == "running" and trial.attempts:
                last = trial.attempts[-1]
                self.leases[trial.trial_id] = Lease(last["worker"], last["attempt"], now + self.lease_s + 2.0)

    def restore(self, studies: dict[str, dict], trials: list[Trial], now: float) -> list[Instruction]:
        """Take the studies and trials back from the ledger after a step whose writes were rolled back
        (server.py `_step`); keep what the ledger does not hold: workers, the robot slot, held long-polls,
        the deadlines of leases that still stand. Returns replies for waits on trials that are gone."""
        old_leases = self.leases
        self.studies, self.trials, self.by_study, self.leases = {}, {}, {}, {}
        self._queues, self._qtoken = {"sim": {}, "real": {}}, {}
        self.finish_seq = self._seq = 0
        self.load(studies, trials, now)
        for trial_id, lease in self.leases.items():
            old = old_leases.get(trial_id)
            if old is not None and (old.worker, old.attempt) == (lease.worker, lease.attempt):
                lease.deadline, lease.token_gone = old.deadline, old.token_gone
        for worker in self.workers.values():
            worker.current = None
        for trial_id, lease in self.leases.items():
            if lease.worker in self.workers:
                self.workers[lease.worker].current = trial_id
        out: list[Instruction] = []
        for trial_id in [t for t in self._waits if t not in self.trials]:
            out += [error_reply(w.handle, "unknown_trial", f"unknown trial {trial_id!r}")
                    for w in self._waits.pop(trial_id)]
        return out

    def forget(self, handles: set[int]) -> None:
        """Drop held long-polls whose requests the shell has answered itself (refused, server.py `_step`)."""
        for held in [*self._pulls.values(), *self._waits.values(), *self._study_waits.values()]:
            held[:] = [p for p in held if p.handle not in handles]

    def _add(self, trial: Trial) -> None:
        self.trials[trial.trial_id] = trial
        self.by_study.setdefault(trial.study, []).append(trial)
        self._seq = max(self._seq, trial.seq)

    # ------------------------------------------------------------ entry point
    def handle(self, event: Event) -> list[Instruction]:
        self._out = []
        try:
            if isinstance(event, Request):
                getattr(self, f"_op_{event.op}")(event.body, event.handle, event.now)
            elif isinstance(event, WorkerAlive):
                self._alive(event)
            elif isinstance(event, WorkerGone):
                self._gone(event)
            elif isinstance(event, Tick):
                self._tick(event.now)
        except Exception as exc:  # a bug must not take the broker down; what was done so far is kept
            log.exception("internal error on %r", event)
            if isinstance(event, Request) and not any(isinstance(i, Reply) and i.handle == event.handle
                                                      for i in self._out):
                self._emit(error_reply(event.handle, "internal", f"internal error: {exc!r}"))
        out, self._out = self._out, []
        return out

    # ------------------------------------------------------------ helpers
    def _emit(self, *instructions: Instruction) -> None:
        self._out.extend(instructions)

    def _log(self, trial_id: str | None, kind: str, now: float, **detail: Any) -> None:
        self._emit(Log(trial_id, kind, detail, now))

    def _persist(self, trial: Trial) -> None:
        self._emit(Persist(trial.record() | {"seq": trial.seq}))

    def _push(self, trial: Trial) -> None:
        token = self._qtoken.get(trial.trial_id, 0) + 1
        self._qtoken[trial.trial_id] = token
        descriptor = task_descriptor(self.studies.get(trial.study, {}).get("task") or {})
        queue = self._queues[trial.fidelity].setdefault(descriptor, [])
        heapq.heappush(queue, (-trial.priority, trial.seq, token, trial.trial_id))

    def _stale(self, entry: QueueEntry) -> bool:
        """An entry of a trial leased, finished or pushed again since (its newer entry counts)."""
        trial_id = entry[3]
        return self.trials[trial_id].state != "queued" or self._qtoken.get(trial_id) != entry[2]

    def _pop(self, fidelity: str, tasks: list[str] | None = None) -> Trial | None:
        """Take the next queued trial that a worker of `tasks` (None: any) can run off its queue."""
        queues = self._queues[fidelity]
        best: list[QueueEntry] | None = None
        for descriptor, queue in list(queues.items()):  # a few: one per kind of task with trials queued
            if not can_run(tasks, descriptor):
                continue
            while queue and self._stale(queue[0]):
                heapq.heappop(queue)
            if not queue:
                del queues[descriptor]  # that task's studies are done: later pulls need not look at it
            elif best is None or queue[0] < best[0]:
                best = queue
        return None if best is None else self.trials[heapq.heappop(best)[3]]

    def _worker(self, name: str, fidelity: str, now: float) -> Worker:
        worker = self.workers.get(name)
        if worker is None:
            worker = self.workers[name] = Worker(name, fidelity)
        worker.fidelity = fidelity
        worker.last_seen = now
        return worker

    def _present(self, name: str, now: float) -> bool:
        worker = self.workers.get(name)
        return worker is not None and (worker.alive or now - worker.last_seen < self.presence)

    def _name_taken(self, name: str, fidelity: str, handle: int | None, now: float) -> bool:
        """Whether a present worker of the other fidelity has this name; then refuse the request (`handle`) or
        ignore the liveliness token (None). State is kept per name: a sim worker under the robot worker's name
        (`--name` given twice) would otherwise take each lease of the robot as its own, and its every pull would
        interrupt the walk the robot is on."""
        worker = self.workers.get(name)
        if worker is None or worker.fidelity == fidelity or not self._present(name, now):
            return False
        if handle is None:
            log.warning("ignored the %s liveliness token of %s: a %s worker has that name", fidelity, name,
                        worker.fidelity)
            return True
        where = f" on {worker.host} (pid {worker.pid})" if worker.host else ""
        self._emit(error_reply(handle, "refused", f"the worker name {name!r} is in use by a {worker.fidelity} "
                                                  f"worker{where}; give each worker a name of its own (--name)"))
        return True

    def _claim_real(self, name: str, handle: int, now: float) -> bool:
        """Give the robot slot to `name` unless another present worker holds it (then refuse)."""
        holder = self.real_holder
        if holder is not None and holder != name and self._present(holder, now):
            info = self.workers[holder]
            where = f" on {info.host} (pid {info.pid})" if info.host else ""
            self._emit(error_reply(handle, "refused", f"the real pool takes one robot worker and {holder!r}{where} "
                                                 f"already holds it; stop it first"))
            self._log(None, "refused", now, worker=name, holder=holder)
            return False
        self.real_holder = name
        return True

    def _assignment(self, trial: Trial, attempt: int) -> dict:
        spec = self.studies[trial.study]
        return {"trial_id": trial.trial_id, "study": trial.study, "fidelity": trial.fidelity, "attempt": attempt,
                "params": trial.params, "bounds": spec["bounds"], "repeats": trial.repeats, "seed": trial.seed,
                "task": spec.get("task", {}), "lease": self.lease_s}

    def _lease(self, trial: Trial, worker: Worker, handle: int, now: float) -> None:
        attempt = len(trial.attempts) + 1
        trial.attempts.append({"worker": worker.name, "attempt": attempt, "started": now, "ended": None,
                               "outcome": None})
        trial.state = "running"
        self.leases[trial.trial_id] = Lease(worker.name, attempt, now + self.lease_s)
        worker.current, worker.progress, worker.message = trial.trial_id, 0.0, None
        self._persist(trial)
        self._log(trial.trial_id, "leased", now, worker=worker.name, attempt=attempt)
        self._emit(Reply(handle, {"ok": True, "assignment": self._assignment(trial, attempt)}))

    def _dispatch(self, fidelity: str, now: float) -> None:
        """Hand queued trials to held pulls, the oldest pull first, each a trial it can run."""
        pulls = self._pulls[fidelity]
        for pull in list(pulls):
            trial = self._pop(fidelity, pull.tasks)
            if trial is not None:
                pulls.remove(pull)
                self._lease(trial, self.workers[pull.worker], pull.handle, now)
            elif pull.tasks is None:
                return  # a pull that takes anything got nothing: nothing is queued

    def _close_attempt(self, trial: Trial, attempt: int, outcome: str, now: float) -> None:
        for entry in trial.attempts:
            if entry["attempt"] == attempt and entry["ended"] is None:
                entry["ended"], entry["outcome"] = now, outcome
        lease = self.leases.pop(trial.trial_id, None)
        if lease is not None:
            holder = self.workers.get(lease.worker)
            if holder is not None and holder.current == trial.trial_id:
                holder.current = None

    def _finish(self, trial: Trial, state: str, now: float) -> None:
        trial.state, trial.finished = state, now
        self.finish_seq += 1
        trial.finish_seq = self.finish_seq
        self._persist(trial)
        self._log(trial.trial_id, state, now, attempt=len(trial.attempts))
        record = trial.record()
        for wait in self._waits.pop(trial.trial_id, []):
            self._emit(Reply(wait.handle, {"ok": True, "record": record}))
        keep = []
        for wait in self._study_waits.get(trial.study, []):
            if wait.since is None or now > wait.since:
                self._emit(Reply(wait.handle, {"ok": True, "records": [record], "more": False}))
            else:
                keep.append(wait)
        self._study_waits[trial.study] = keep

    def _lose(self, trial: Trial, reason: str, now: float) -> None:
        """The current attempt is gone without a result: requeue (sim, within the bound), else fail;
        a real trial is never re-run by itself."""
        lease = self.leases.get(trial.trial_id)
        attempt = lease.attempt if lease else len(trial.attempts)
        worker = lease.worker if lease else "?"
        self._close_attempt(trial, attempt, f"lost: {reason}", now)
        trial.reasons.append(f"attempt {attempt} on {worker}: {reason}")
        if trial.fidelity == "real":
            self._finish(trial, "interrupted", now)
        elif _tries(trial) >= self.max_attempts:
            self._finish(trial, "failed", now)
        else:
            trial.state = "queued"
            self._persist(trial)
            self._log(trial.trial_id, "requeued", now, worker=worker, attempt=attempt, reason=reason)
            self._push(trial)
            self._dispatch(trial.fidelity, now)

    # ------------------------------------------------------------ liveness
    def _alive(self, event: WorkerAlive) -> None:
        if self._name_taken(event.worker, event.fidelity, None, event.now):
            return
        worker = self._worker(event.worker, event.fidelity, event.now)
        worker.alive = True

    def _gone(self, event: WorkerGone) -> None:
        worker = self.workers.get(event.worker)
        if worker is None or worker.fidelity != event.fidelity:  # not this worker's token (`_name_taken`)
            return
        worker.alive = False
        worker.last_seen = min(worker.last_seen, event.now - self.presence)
        if self.real_holder == event.worker:
            self.real_holder = None
        for pull in [p for p in self._pulls[worker.fidelity] if p.worker == event.worker]:
            self._pulls[worker.fidelity].remove(pull)  # answered so that the shell lets its query go
            self._emit(Reply(pull.handle, {"ok": True, "assignment": None}))
        for trial_id, lease in list(self.leases.items()):
            if lease.worker != event.worker:
                continue
            trial = self.trials[trial_id]
            if trial.fidelity == "real":
                lease.deadline = min(lease.deadline, event.now + self.death_grace)
                lease.token_gone = True
            else:
                self._log(trial_id, "worker_gone", event.now, worker=event.worker)
                self._lose(trial, f"worker {event.worker} is gone (liveliness token deleted)", event.now)

    def _tick(self, now: float) -> None:
        for name in [n for n, w in self.workers.items()
                     if not w.alive and w.current is None and now - w.last_seen > FORGET_WORKER_S]:
            del self.workers[name]  # long gone: keep `status` short across many worker restarts
        for trial_id, lease in list(self.leases.items()):
            if lease.deadline < now:
                self._log(trial_id, "lease_expired", now, worker=lease.worker, attempt=lease.attempt)
                if lease.token_gone:  # a real trial's worker: its token went, and the grace passed
                    why = (f"worker {lease.worker} is gone (liveliness token deleted) and sent no heartbeat "
                           f"within the {self.death_grace:g} s grace")
                else:
                    why = f"lease expired (no heartbeat from {lease.worker})"
                self._lose(self.trials[trial_id], why, now)
        for fidelity, pulls in self._pulls.items():
            for pull in [p for p in pulls if p.deadline <= now]:
                pulls.remove(pull)
                self._emit(Reply(pull.handle, {"ok": True, "assignment": None}))
        for trial_id, waits in list(self._waits.items()):
            for wait in [w for w in waits if w.deadline <= now]:
                waits.remove(wait)
                self._emit(Reply(wait.handle, {"ok": True, "record": self.trials[trial_id].record()}))
            if not waits:
                del self._waits[trial_id]
        for study, waits in self._study_waits.items():
            for wait in [w for w in waits if w.deadline <= now]:
                waits.remove(wait)
                self._emit(Reply(wait.handle, {"ok": True, "records": [], "more": False}))

    # ------------------------------------------------------------ studies and submission
    def _op_create_study(self, body: dict, handle: int, now: float) -> None:
        name, spec = body["study"], body["spec"]
        old = self.studies.get(name)
        if old is not None:
            if json.dumps(old, sort_keys=True) == json.dumps(spec, sort_keys=True):
                self._emit(Reply(handle, {"ok": True, "created": False}))
            else:
                self._emit(error_reply(handle, "conflict", f"study {name!r} exists with a different spec ("
                                       f"{spec_differences(old, spec)})"))
            return
        self.studies[name] = spec
        self._emit(PersistStudy(name, spec, now))
        self._log(None, "study_created", now, study=name)
        self._emit(Reply(handle, {"ok": True, "created": True}))

    def _op_submit(self, body: dict, handle: int, now: float) -> None:
        spec = self.studies.get(body["study"])
        if spec is None:
            known = ", ".join(sorted(self.studies)[:10]) or "none yet"  # a typo, or no optimizer has started
            self._emit(error_reply(handle, "unknown_study", f"unknown study {body['study']!r} at this broker (its "
                                   f"studies: {known}); `simreal optimize STUDY` against it creates one"))
            return
        bounds, params = spec["bounds"], body["params"]
        if set(params) != set(bounds):
            self._emit(error_reply(handle, "invalid", f"params {sorted(params)} do not match the study's parameters "
                                                 f"{sorted(bounds)}"))
            return
        for key, value in params.items():
            lo, hi = bounds[key]
            if not lo <= value <= hi:
                self._emit(error_reply(handle, "invalid",
                                       f"param {key}={value} is outside the study's bounds [{lo}, {hi}]"))
                return
        old = self.trials.get(body["trial_id"])
        if old is not None:
            fields = ("study", "fidelity", "params", "repeats", "seed", "priority")
            same = all(getattr(old, k) == body[k] for k in fields)
            if same:  # a resubmission after a lost reply
                self._emit(Reply(handle, {"ok": True, "trial_id": old.trial_id, "existing": True}))
            else:
                self._emit(error_reply(handle, "conflict", f"trial {old.trial_id!r} exists with different content"))
            return
        self._seq += 1
        trial = Trial(body["trial_id"], body["study"], body["fidelity"], dict(params), body["repeats"], body["seed"],
                      body["priority"], "queued", now, self._seq, meta=dict(body.get("meta") or {}))
        self._add(trial)
        self._persist(trial)
        self._log(trial.trial_id, "submitted", now, fidelity=trial.fidelity)
        self._emit(Reply(handle, {"ok": True, "trial_id": trial.trial_id, "existing": False}))
        self._push(trial)
        self._dispatch(trial.fidelity, now)

    # ------------------------------------------------------------ the worker's side
    def _op_hello(self, body: dict, handle: int, now: float) -> None:
        if self._name_taken(body["worker"], body["fidelity"], handle, now):
            return
        if body["fidelity"] == "real" and not self._claim_real(body["worker"], handle, now):
            return
        worker = self._worker(body["worker"], body["fidelity"], now)
        worker.host, worker.pid, worker.tasks = body["host"], body["pid"], body["tasks"]
        worker.note = body["message"]
        self._emit(Reply(handle, {"ok": True, "lease": self.lease_s}))

    def _op_next(self, body: dict, handle: int, now: float) -> None:
        name, fidelity = body["worker"], body["fidelity"]
        if self._name_taken(name, fidelity, handle, now):
            return
        if fidelity == "real" and not self._claim_real(name, handle, now):
            return
        worker = self._worker(name, fidelity, now)
        worker.tasks, worker.note = body["tasks"], None
        for trial_id, lease in list(self.leases.items()):
            if lease.worker == name:  # one trial at a time: a worker that pulls has given this one up
                self._lose(self.trials[trial_id], f"worker {name} pulled again without delivering", now)
        for pull in [p for p in self._pulls[fidelity] if p.worker == name]:
            self._pulls[fidelity].remove(pull)
            self._emit(Reply(pull.handle, {"ok": True, "assignment": None}))
        trial = self._pop(fidelity, body["tasks"])
        if trial is not None:
            self._lease(trial, worker, handle, now)
        elif body["wait"] > 0:
            self._pulls[fidelity].append(Pending(handle, now + body["wait"], worker=name, tasks=body["tasks"]))
        else:
            self._emit(Reply(handle, {"ok": True, "assignment": None}))

    def _holds(self, body: dict) -> bool:
        lease = self.leases.get(body["trial_id"])
        return lease is not None and lease.worker == body["worker"] and lease.attempt == body["attempt"]

    def _op_heartbeat(self, body: dict, handle: int, now: float) -> None:
        if self._name_taken(body["worker"], body["fidelity"], handle, now):
            return
        worker = self._worker(body["worker"], body["fidelity"], now)
        if self._holds(body):
            lease = self.leases[body["trial_id"]]
            lease.deadline, lease.token_gone = now + self.lease_s, False  # it lives, whatever its token did
            worker.current, worker.progress, worker.message = body["trial_id"], body["progress"], body["message"]
            self._emit(Reply(handle, {"ok": True, "cancel": False}))
        else:
            self._emit(Reply(handle, {"ok": True, "cancel": True}))

    def _deliverable(self, body: dict, handle: int, now: float) -> Trial | None:
        """The trial a result or failure may be recorded for, or None after replying why not."""
        trial = self.trials.get(body["trial_id"])
        if trial is None:
            self._emit(error_reply(handle, "unknown_trial", f"unknown trial {body['trial_id']!r}"))
            return None
        if trial.state in ("done", "abandoned"):
            self._log(trial.trial_id, "duplicate", now, worker=body["worker"], attempt=body["attempt"])
            self._emit(Reply(handle, {"ok": True, "recorded": False, "state": trial.state}))
            return None
        if self._holds(body):
            return trial
        # An attempt of this trial that ran (a released one delivers no result) and was lost: its late result
        # is as good as any while nothing else runs the trial - queued again, or its last attempt counted
        # `failed` (a sim trial out of attempts: the lease expired moments before the result came) or
        # `interrupted` (a real one).
        mine = any(a["worker"] == body["worker"] and a["attempt"] == body["attempt"]
                   and not _released(a) for a in trial.attempts)
        if mine and trial.trial_id not in self.leases:
            if trial.state == "queued" or body["attempt"] == len(trial.attempts):
                return trial
            self._log(trial.trial_id, "duplicate", now, worker=body["worker"], attempt=body["attempt"])
            self._emit(Reply(handle, {"ok": True, "recorded": False, "state": trial.state}))
            return None
        lease = self.leases.get(trial.trial_id)
        holder = f"leased to {lease.worker} (attempt {lease.attempt})" if lease else "not leased to it"
        self._emit(error_reply(handle, "conflict", f"trial {trial.trial_id!r} is {holder}, not to "
                                              f"{body['worker']} (attempt {body['attempt']})"))
        return None

    def _fits(self, trial: Trial, body: dict, added: dict, handle: int) -> bool:
        """Whether the trial's record with `added` (what the request puts in it) stays within MAX_RECORD; else
        refuse the request, which changes nothing: a record that no reply can carry could never be read back
        (`get`, `wait`), and it would stop every page of `trials` and `finished` that reaches it for good."""
        size = packed_size(trial.record()) + packed_size(added)
        if size <= MAX_RECORD:
            return True
        self._emit(error_reply(handle, "too_large", f"trial {trial.trial_id!r} would have a record of {size} bytes "
                                                    f"with this {'result' if 'costs' in added else 'failure'}, over "
                                                    f"the {MAX_RECORD}-byte limit; nothing was recorded"))
        log.warning("refused an oversized outcome of trial %s from %s (%d bytes)", trial.trial_id, body["worker"], size)
        return False

    def _op_result(self, body: dict, handle: int, now: float) -> None:
        trial = self._deliverable(body, handle, now)
        if trial is None:
            return
        if not self._fits(trial, body, {k: body[k] for k in ("cost", "costs", "fell", "components", "duration")},
                          handle):
            return
        self._close_attempt(trial, body["attempt"], "done", now)
        for entry in trial.attempts:  # a late result of an attempt already counted as lost
            if entry["attempt"] == body["attempt"] and entry["outcome"] != "done":
                entry["outcome"], entry["ended"] = "done", now
        trial.cost, trial.costs, trial.fell = body["cost"], body["costs"], body["fell"]
        trial.components, trial.duration = body["components"], body["duration"]
        self._finish(trial, "done", now)
        self._emit(Reply(handle, {"ok": True, "recorded": True, "state": "done"}))

    def _op_failure(self, body: dict, handle: int, now: float) -> None:
        trial = self._deliverable(body, handle, now)
        if trial is None:
            return
        if not self._holds(body):  # the failure of an attempt already counted as lost changes nothing
            self._emit(Reply(handle, {"ok": True, "recorded": False, "state": trial.state}))
            return
        if not self._fits(trial, body, {"reason": body["reason"], "outcome": body["reason"]}, handle):  # both keep it
            return
        kind = "interrupted" if body["interrupted"] else "failed"
        self._close_attempt(trial, body["attempt"], f"{kind}: {body['reason']}", now)
        trial.reasons.append(f"attempt {body['attempt']} on {body['worker']}: {body['reason']}")
        if trial.fidelity == "real":
            self._finish(trial, kind, now)
        elif _tries(trial) >= self.max_attempts:
            self._finish(trial, "failed", now)
        else:
            trial.state = "queued"
            self._persist(trial)
            self._log(trial.trial_id, "requeued", now, worker=body["worker"], attempt=body["attempt"],
                      reason=body["reason"])
            self._push(trial)
            self._dispatch(trial.fidelity, now)
        self._emit(Reply(handle, {"ok": True, "recorded": True, "state": trial.state}))

    def _op_release(self, body: dict, handle: int, now: float) -> None:
        """The lease holder hands back an attempt it has not started (it was stopped during its pull), or a
        simulation it stopped: nothing moved, so the trial is queued again, a real one too, and the attempt
        does not count."""
        trial = self.trials.get(body["trial_id"])
        if trial is None:
            self._emit(error_reply(handle, "unknown_trial", f"unknown trial {body['trial_id']!r}"))
            return
        if not self._holds(body):  # lost meanwhile (lease expired, another pull) or a copy: changes nothing
            self._emit(Reply(handle, {"ok": True, "recorded": False, "state": trial.state}))
            return
        self._close_attempt(trial, body["attempt"], f"{RELEASED}{body['reason']}", now)
        trial.state = "queued"
        self._persist(trial)
        self._log(trial.trial_id, "released", now, worker=body["worker"], attempt=body["attempt"],
                  reason=body["reason"])
        self._emit(Reply(handle, {"ok": True, "recorded": True, "state": "queued"}))
        self._push(trial)
        self._dispatch(trial.fidelity, now)


RELEASED = "released: "  # the outcome prefix of an attempt handed back unstarted (`release`)


def _released(attempt: dict) -> bool:
    return (attempt["outcome"] or "").startswith(RELEASED)


def _tries(trial: Trial) -> int:
    """Attempts that count against max_attempts: all but those handed back unstarted."""
    return sum(not _released(a) for a in trial.attempts)
