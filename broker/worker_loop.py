"""The worker side of the broker: pull a trial, run `evaluate`, heartbeat meanwhile, deliver the outcome.

    serve(fidelity, evaluate, connect=None, zenoh_config=None, worker_name=None, on_ready=None, tasks=None)

blocks and serves trials one at a time, of the task descriptors `tasks` only (protocol/tasks.py; None: any). It
holds a liveliness token `simreal/alive/<fidelity>/<name>`, sends a heartbeat every `heartbeat` seconds while a
trial runs (extending the attempt's lease, carrying `ctx.progress(...)`), and re-delivers each result or failure
until the broker answers it, so a broker restart loses nothing (once stopped, it tries for a short time only: a sim
result once more, a real trial's result for up to REAL_RESULT_PATIENCE seconds, since the robot walked it). A trial
received after `stop` was set (SIGINT/SIGTERM during the pull) is not run but handed back (`release`) for the next
worker, and so is a simulation that the stop cut short (a real trial stopped midway is `interrupted`, never
re-run). When the broker says the attempt is no longer wanted (requeued elsewhere, abandoned) `ctx.cancelled` is
set; `evaluate` may stop early, and whatever it returns is ignored by the broker if another attempt won. A second
robot worker is refused: `WorkerRefused`.
"""
from __future__ import annotations

import logging
import os
import socket
import threading
import time
from dataclasses import dataclass, field
from typing import Any, Callable

from simreal.broker.link import BrokerError, BrokerUnavailable, StoppedWaiting, call, call_once, open_session
from simreal.protocol import keys
from simreal.protocol.messages import ASSIGNMENT, REQUESTS, ProtocolError, task_list, validate

log = logging.getLogger("simreal.worker")
RELEASE_REASON = "the worker was stopped before it started the trial"
SILENCE_NOTICE_S = 10.0  # a broker restart on its ledger takes a second or two; longer, the worker says so
SIM_STOPPED_REASON = "the worker was stopped mid-simulation"
# Seconds a stopped worker keeps re-delivering the result of a real trial that the broker has not answered
# (it is restarting, or the network is down): the robot walked it, and a result given up here is a trial
# the ledger calls `interrupted` and an operator has the robot walk again. A sim result is given up at once.
# Below the 15 s `simreal run` gives its robot worker to stop (cli/run.py STOP_TIMEOUT): where the broker is
# gone for good, the worker still exits by itself rather than being killed.
REAL_RESULT_PATIENCE = 10.0


class TrialFailed(Exception):
    """Raised by `evaluate` for a failure with a reason."""


class TrialInterrupted(Exception):
    """Raised by `evaluate` when a real trial was stopped midway: reported `interrupted`, never done."""


class TrialNotStarted(Exception):
    """Raised by `evaluate` before anything of the trial ran (the worker is stopping): the attempt is handed
    back (`release`) for the next worker instead of being reported failed or interrupted."""


class WorkerRefused(RuntimeError):
    """The broker refused this worker (the real pool already has its robot worker)."""


@dataclass
class TrialContext:
    trial_id: str
    study: str
    fidelity: str
    attempt: int
    params: dict[str, float]
    bounds: dict[str, tuple[float, float]]
    repeats: int
    seed: int
    task: dict
    worker: str = ""
    lease: float = 3.0
    cancelled: threading.Event = field(default_factory=threading.Event)
    _progress: float = 0.0
    _message: str | None = None

    def progress(self, fraction: float, message: str | None = None) -> None:
        """Report progress in [0, 1]; it rides on the next heartbeat."""
        self._progress = min(1.0, max(0.0, float(fraction))) if fraction == fraction else 0.0
        self._message = None if message is None else str(message)[:1000]


def default_worker_name(fidelity: str) -> str:
    host = "".join(c if c.isalnum() or c in "_.-" else "-" for c in socket.gethostname())[:60] or "host"
    return f"{fidelity}-{host}-{os.getpid()}"


def _outcome(ctx: TrialContext, evaluate: Callable[[TrialContext], dict], worker: str) -> tuple[str, dict]:
    """Run `evaluate` and turn what it does into a `result`, `failure` or `release` request."""
    base = {"worker": worker, "trial_id": ctx.trial_id, "attempt": ctx.attempt}
    started = time.monotonic()
    try:
        out = evaluate(ctx)
    except TrialNotStarted as exc:
        return "release", {**base, "reason": (str(exc) or RELEASE_REASON)[:1000]}
    except TrialInterrupted as exc:
        return "failure", {**base, "reason": str(exc) or "interrupted", "interrupted": True}
    except Exception as exc:  # noqa: BLE001 - any failure of evaluate is the trial's, with its text as reason
        reason = str(exc) or type(exc).__name__
        return "failure", {**base, "reason": reason[:10_000], "interrupted": False}
    try:
        if not isinstance(out, dict):
            raise ProtocolError(f"evaluate returned {type(out).__name__}, expected a dict")
        cost = out.get("cost")
        result = {**base, "cost": cost, "costs": list(out.get("costs", [cost])), "fell": bool(out.get("fell", False)),
                  "components": dict(out.get("components", {})), "duration": time.monotonic() - started}
        unknown = set(out) - {"cost", "costs", "fell", "components"}
        if unknown:
            raise ProtocolError(f"unknown result field(s) {sorted(unknown)}")
        validate(REQUESTS["result"], {"v": 1, **result}, "result")
        return "result", result
    except (ProtocolError, TypeError, ValueError) as exc:
        return "failure", {**base, "reason": f"evaluate returned an invalid result: {exc}", "interrupted": False}


def _release(worker: str, assignment: dict, reason: str) -> tuple[str, dict]:
    """The `release` request that hands `assignment`'s attempt back to the broker."""
    return "release", {"worker": worker, "trial_id": assignment["trial_id"], "attempt": assignment["attempt"],
                       "reason": reason}


class _Worker:
    def __init__(self, fidelity: str, evaluate: Callable, connect: Any, zenoh_config: str | None,
                 name: str, on_ready: Callable[[], Any] | None, stop: threading.Event,
                 heartbeat: float, pull_wait: float, tasks: list[str] | None = None) -> None:
        self.fidelity, self.evaluate, self.name, self.on_ready = fidelity, evaluate, name, on_ready
        self.tasks = tasks
        self.connect, self.zenoh_config, self.stop = connect, zenoh_config, stop
        self.heartbeat, self.pull_wait = heartbeat, pull_wait
        self.current: TrialContext | None = None
        self._silent_since: float | None = None  # since when the broker has not answered a call (None: it has)
        self._said_silent = False
        self._waiting_said, self._waiting_at = "", 0.0  # the last reason not to pull told to the broker, and when
        self.session = None
        self._done = threading.Event()  # ends the heartbeat thread

    def _call(self, op: str, fields: dict, hold: float = 0.0) -> dict | None:
        """One try; None when the broker did not answer (it is restarting or gone)."""
        try:
            reply = call_once(self.session, op, fields, timeout=2.0 + hold)
        except BrokerError as exc:
            if exc.code == "refused":
                raise WorkerRefused(str(exc)) from None
            self._heard()
            raise
        if reply is None:
            self._unanswered()
        else:
            self._heard()
        return reply

    def _hello(self, message: str | None = None) -> dict | None:
        return self._call("hello", {"worker": self.name, "fidelity": self.fidelity, "host": socket.gethostname()[:256],
                                    "pid": os.getpid(), "tasks": self.tasks, "message": message})

    def _say_waiting(self, why: str) -> None:
        """A hello with `why`, at most once a heartbeat period: it keeps the worker seen, with its reason in
        `simreal status`, where a worker that pulled nothing for a lease looked frozen."""
        now = time.monotonic()
        if why != self._waiting_said or now - self._waiting_at >= self.heartbeat:
            self._hello(why[:256])
            self._waiting_said, self._waiting_at = why, now

    def _unanswered(self) -> None:
        """Say once per outage, after SILENCE_NOTICE_S, that the broker does not answer: a worker that went on
        in silence for minutes looked as if it had hung (it keeps trying, and loses nothing)."""
        now = time.monotonic()
        if self._silent_since is None:
            self._silent_since = now
        elif not self._said_silent and now - self._silent_since >= SILENCE_NOTICE_S:
            self._said_silent = True
            log.warning("the broker does not answer (for %.0f s: restarting, or gone?); the %s worker %s keeps "
                        "trying", now - self._silent_since, self.fidelity, self.name)

    def _heard(self) -> None:
        if self._said_silent:
            log.warning("the broker answers again, after %.0f s", time.monotonic() - (self._silent_since or 0.0))
        self._silent_since, self._said_silent = None, False

    def _beat(self) -> None:
        while not self._done.wait(self.heartbeat):
            ctx = self.current
            if ctx is None:
                continue
            if self.stop.is_set():
                ctx.cancelled.set()  # asked to stop: let evaluate end early
            try:
                reply = call_once(self.session, "heartbeat", {
                    "worker": self.name, "fidelity": self.fidelity, "trial_id": ctx.trial_id,
                    "attempt": ctx.attempt, "progress": ctx._progress, "message": ctx._message}, timeout=1.0)
            except Exception as exc:  # noqa: BLE001 - a lost heartbeat is retried at the next beat
                log.debug("heartbeat failed: %s", exc)
                continue
            if reply is not None and reply.get("cancel") and not ctx.cancelled.is_set():
                log.info("broker no longer wants trial %s attempt %d", ctx.trial_id, ctx.attempt)
                ctx.cancelled.set()

    def _deliver(self, op: str, fields: dict, patience: float = 0.0) -> None:
        """Re-deliver until the broker answers; once `stop` is set, for `patience` more seconds at most
        (counted from when this sees the stop, however long the broker was gone before)."""
        delay = 0.05
        deadline: float | None = None
        while True:
            try:
                reply = self._call(op, fields)
            except BrokerError as exc:
                log.warning("broker refused %s for trial %s: %s", op, fields["trial_id"], exc)
                if op == "result" and exc.code == "too_large":
                    # The attempt ran but its result cannot be kept: its failure says why, where otherwise the
                    # lease would be lost at the next pull with no word of the reason.
                    self._deliver("failure", {k: fields[k] for k in ("worker", "trial_id", "attempt")} | {
                        "reason": f"the broker refused the result: {exc}"[:10_000], "interrupted": False}, patience)
                return
            if reply is not None:
                return
            if self.stop.is_set():
                if deadline is None:
                    deadline = time.monotonic() + patience
                    if patience > 0:
                        log.warning("stopping: the broker does not answer; delivering the %s of trial %s for up "
                                    "to %.0f s more", op, fields["trial_id"], patience)
                if time.monotonic() >= deadline:
                    log.warning("stopping with the %s of trial %s undelivered", op, fields["trial_id"])
                    return
            time.sleep(delay)
            delay = min(delay * 1.5, 0.5)

    def run(self, max_trials: int | None) -> int:
        served = 0
        try:
            self.session = open_session(self.connect, self.zenoh_config, None, self.stop)
        except StoppedWaiting as stopped:  # stopped before any broker answered: a stop like any other
            log.warning("%s; the %s worker %s stops", stopped, self.fidelity, self.name)
            return served
        token = self.session.liveliness().declare_token(keys.alive(self.fidelity, self.name))
        beat = threading.Thread(target=self._beat, name="heartbeat", daemon=True)
        beat.start()
        try:
            while not self.stop.is_set():  # hello until answered
                hello = self._hello()
                if hello is not None:
                    # at least four heartbeats per lease, so one or two lost ones do not cost the attempt
                    self.heartbeat = min(self.heartbeat, float(hello.get("lease", self.heartbeat * 4)) / 4)
                    break
                time.sleep(0.1)
            log.info("worker %s serving %s trials", self.name, self.fidelity)
            while not self.stop.is_set() and (max_trials is None or served < max_trials):
                if self.on_ready is not None:
                    waiting = self.on_ready()
                    if isinstance(waiting, str):  # not ready to pull (a robot worker without its port): say why
                        self._say_waiting(waiting)
                        self.stop.wait(0.5)
                        continue
                reply = self._call("next", {"worker": self.name, "fidelity": self.fidelity,
                                            "wait": self.pull_wait, "tasks": self.tasks}, hold=self.pull_wait)
                if reply is None:
                    time.sleep(0.05)
                    continue
                if reply.get("assignment") is None:
                    continue
                try:
                    a = validate(ASSIGNMENT, {"v": 1, **reply["assignment"]}, "assignment")
                except ProtocolError as exc:
                    log.error("ignored a malformed assignment: %s", exc)
                    continue
                if self.stop.is_set():
                    # Stopped while the pull was in flight: do not start it (for the robot: do not power up
                    # and walk after Ctrl-C).
                    op, fields = _release(self.name, a, RELEASE_REASON)
                else:
                    ctx = TrialContext(a["trial_id"], a["study"], a["fidelity"], a["attempt"], a["params"],
                                       {k: (float(v[0]), float(v[1])) for k, v in a["bounds"].items()},
                                       a["repeats"], a["seed"], a["task"], worker=self.name, lease=a["lease"])
                    self.current = ctx
                    try:
                        op, fields = _outcome(ctx, self.evaluate, self.name)
                    finally:
                        self.current = None
                    if op == "failure" and self.fidelity == "sim" and self.stop.is_set():
                        # A simulation this worker's stop cut short is handed back, not failed: it has no
                        # effects, and an attempt spent by each Ctrl-C would fail a trial after three stops.
                        op, fields = _release(self.name, a, f"{SIM_STOPPED_REASON} ({fields['reason'][:200]})")
                    elif op == "failure":
                        log.warning("trial %s %s: %s", a["trial_id"],
                                    "interrupted" if fields["interrupted"] else "failed", fields["reason"])
                if op == "release":
                    # Not started (stopped during the pull, or evaluate saw the stop first), or a simulation
                    # cut short: handed back, the trial goes to the next worker at once, a real one too (nothing
                    # moved); undelivered, its lease expires as for a dead worker.
                    log.info("stopping: handing back trial %s attempt %d", a["trial_id"], a["attempt"])
                    self._deliver(op, fields, patience=min(5.0, a["lease"]))
                    break
                # a stopped worker gives a real trial's walked result more time than a simulation's
                self._deliver(op, fields, patience=REAL_RESULT_PATIENCE if op == "result" and self.fidelity == "real"
                              else 0.0)
                served += 1
        finally:
            self._done.set()
            beat.join(timeout=2.0)
            token.undeclare()
            self.session.close()
        return served


def serve(fidelity: str = "sim", evaluate: Callable[[TrialContext], dict] | None = None, connect: Any = None,
          zenoh_config: str | None = None, worker_name: str | None = None,
          on_ready: Callable[[], Any] | None = None, *, stop: threading.Event | None = None,
          max_trials: int | None = None, heartbeat: float = 0.5, pull_wait: float = 1.0,
          tasks: list[str] | None = None) -> int:
    """Serve trials of `fidelity` with `evaluate` until `stop` is set (or `max_trials` are done); of the task
    descriptors `tasks` only (e.g. ["gait"]; None: any), so that trials this worker cannot run go to one that can.
    `on_ready()` runs before each pull; a string it returns is why the worker cannot pull yet (a robot worker
    without its port): told to the broker in a hello, `simreal status` shows it, and on_ready is asked again.

    Returns the number of trials served (0 if `stop` is set before any broker answered). Raises WorkerRefused
    when the broker refuses this worker.
    """
    if fidelity not in ("sim", "real"):
        raise ValueError(f"fidelity must be 'sim' or 'real', got {fidelity!r}")
    if evaluate is None:
        raise ValueError("serve needs an evaluate(ctx) -> dict callable")
    name = keys.check_name("worker name", worker_name or default_worker_name(fidelity))
    if tasks is not None:
        tasks = task_list("tasks", list(tasks))  # a bad descriptor fails here, not at every pull
    worker = _Worker(fidelity, evaluate, connect, zenoh_config, name, on_ready, stop or threading.Event(),
                     heartbeat, pull_wait, tasks)
    return worker.run(max_trials)


__all__ = ["serve", "TrialContext", "TrialFailed", "TrialInterrupted", "TrialNotStarted", "WorkerRefused",
           "BrokerUnavailable", "call", "default_worker_name"]
