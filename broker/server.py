"""The broker's shell: a Zenoh session (by default the router itself) around `Dispatch` and `Ledger`.

Zenoh callbacks only enqueue (REFERENCE.md §9: callbacks must not block and run one at a time); one
core thread takes each event, steps the state machine, commits the step's ledger writes, and only then
sends the step's replies. Events that arrive while one step commits are stepped together and share
one commit (group commit: still nothing is acknowledged before it is durable); an event whose changes
cannot be written is refused alone, without ending the broker (`_step`). A tick every `TICK` seconds
expires leases and held long-polls.
"""
from __future__ import annotations

import logging
import os
import queue
import threading
import time
from typing import Any

import zenoh

from simreal.broker.dispatch import Dispatch
from simreal.broker.events import Reply, Request, Tick, WorkerAlive, WorkerGone, error_reply
from simreal.broker.ledger import Ledger
from simreal.protocol import keys
from simreal.protocol.messages import FIDELITIES, ProtocolError, decode_request, encode

log = logging.getLogger("simreal.broker")
TICK = 0.05
BATCH = 64  # events per group commit


class Broker:
    def __init__(self, ledger_path: str, config: zenoh.Config, lease: float = 3.0, max_attempts: int = 3,
                 sync: str = "normal", where: str = "") -> None:
        self.ledger_path = ledger_path
        self.where = where  # the endpoints, for the log: what an operator checks after --listen tcp/0.0.0.0:7447
        self.config = config
        self.dispatch = Dispatch(lease=lease, max_attempts=max_attempts)
        self.sync = sync
        self._events: queue.SimpleQueue = queue.SimpleQueue()
        self._queries: dict[int, zenoh.Query] = {}
        self._next_handle = 0
        self.ready = threading.Event()

    # Zenoh callbacks: enqueue only.
    def _on_query(self, query: zenoh.Query) -> None:
        self._events.put(("query", query))

    def _on_alive(self, sample: zenoh.Sample) -> None:
        self._events.put(("alive", sample))

    def run(self, stop: threading.Event) -> None:
        session = zenoh.open(self.config)  # before the ledger: a port in use leaves no new ledger file behind
        ledger: Ledger | None = None
        try:
            ledger = Ledger(self.ledger_path, sync=self.sync)
            studies, trials = ledger.load()
            self.dispatch.load(studies, trials, time.time())
            log.info("ledger %s: %d studies, %d trials", self.ledger_path, len(studies), len(trials))
            queryable = session.declare_queryable(keys.RPC_ALL, self._on_query)
            alive = session.liveliness().declare_subscriber(keys.ALIVE_ALL, self._on_alive, history=True)
            self.ready.set()
            log.info("broker ready (pid %d)%s", os.getpid(), f" {self.where}" if self.where else "")
            try:
                self._loop(ledger, stop)
            finally:
                alive.undeclare()
                queryable.undeclare()
        finally:
            for query in self._queries.values():
                query.drop()
            self._queries.clear()
            session.close()
            if ledger is not None:
                ledger.close()

    def _loop(self, ledger: Ledger, stop: threading.Event) -> None:
        next_tick = time.time() + TICK
        while not stop.is_set():
            try:
                batch = [self._events.get(timeout=max(0.0, next_tick - time.time()))]
            except queue.Empty:
                batch = []
            while batch and len(batch) < BATCH:  # group commit: what already waits shares one commit
                try:
                    batch.append(self._events.get_nowait())
                except queue.Empty:
                    break
            now = time.time()
            events = [self._event(kind, item, now) for kind, item in batch]
            if now >= next_tick:
                events.append(Tick(now))
                next_tick = now + TICK
            self._step(ledger, [e for e in events if e is not None])

    def _event(self, kind: str, item: Any, now: float) -> Any:
        if kind == "query":
            return self._request(item, now)
        return self._liveliness(item, now)

    def _step(self, ledger: Ledger, events: list[Any]) -> None:
        """Step each event and write its changes (a savepoint each), commit once, and only then reply.

        An event whose changes cannot be written (data the ledger cannot store, which validation should
        have refused, or a bug) is refused alone; the others of the batch are committed and answered. The
        state machine has already applied that event in memory, so it is rebuilt from the ledger at once
        (which then holds the batch up to that event), before the next event is stepped: the only way
        that is right for every kind of change without undo code for each. A snapshot of the state
        before every event would do the same but cost on every event; this costs a ledger read, only on
        that rare path. A failed commit loses the batch: each of its requests gets an error, and the
        state is rebuilt likewise. Replies that a lost event made to other, held requests (a pull, a
        wait) are withdrawn: their queries end without a reply, and their senders ask again."""
        replies: list[Reply] = []
        withdrawn: list[int] = []
        ledger.begin()
        try:
            for event in events:
                instructions = self.dispatch.handle(event)
                try:
                    ledger.write(instructions)
                except Exception as exc:  # noqa: BLE001 - one event's failure must not end the broker
                    if not ledger.in_transaction:
                        raise  # SQLite gave the whole transaction up: handled as a failed commit
                    log.exception("could not store the changes of %.300r: refused, state rebuilt", event)
                    own = event.handle if isinstance(event, Request) else None
                    replies += self._restore(ledger, {own} if own is not None else set())
                    withdrawn += [i.handle for i in instructions if isinstance(i, Reply) and i.handle != own]
                    if own is not None:
                        data_error = (TypeError, ValueError, OverflowError, RecursionError)  # json.dumps, binding
                        code = "invalid" if isinstance(exc, data_error) else "internal"
                        replies.append(error_reply(own, code, f"the request's data cannot be stored in the ledger "
                                                              f"({type(exc).__name__}: {exc}); nothing was changed"))
                    continue
                replies += [i for i in instructions if isinstance(i, Reply)]
            ledger.commit()
        except Exception as exc:  # noqa: BLE001 - e.g. a disk error; the broker goes on if the ledger reads
            log.exception("the ledger could not commit a batch of %d events: refused, state rebuilt", len(events))
            ledger.rollback()
            own = {e.handle for e in events if isinstance(e, Request)}
            withdrawn = sorted(set(withdrawn) | ({r.handle for r in replies} - own))
            replies = self._restore(ledger, own) + [
                error_reply(h, "internal", f"the ledger could not commit: {type(exc).__name__}: {exc}")
                for h in sorted(own)]
        for handle in withdrawn:
            self._drop(handle)
        for reply in replies:
            self._reply(reply.handle, reply.body)

    def _restore(self, ledger: Ledger, answered: set[int]) -> list[Reply]:
        """Rebuild the state machine from the ledger; `answered`: requests refused here, not to be held."""
        studies, trials = ledger.load()  # inside the transaction: what this batch wrote so far is seen
        self.dispatch.forget(answered)
        return [r for r in self.dispatch.restore(studies, trials, time.time()) if isinstance(r, Reply)]

    def _request(self, query: zenoh.Query, now: float) -> Request | None:
        op = keys.op_of(str(query.key_expr))
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            body = decode_request(op, payload)
        except ProtocolError as exc:
            log.warning("refused a request on %s: %s", query.key_expr, exc)
            self._send(query, {"ok": False, "code": "invalid", "error": str(exc)})
            return None
        except Exception as exc:  # noqa: BLE001 - a bug in validation must not end the broker's loop
            log.exception("could not decode a request on %s", query.key_expr)
            self._send(query, {"ok": False, "code": "invalid", "error": f"cannot decode the request: {exc!r:.200}"})
            return None
        self._next_handle += 1
        self._queries[self._next_handle] = query
        return Request(op, body, self._next_handle, now)

    def _liveliness(self, sample: zenoh.Sample, now: float) -> Any:
        parsed = keys.parse_alive(str(sample.key_expr))
        if parsed is None or parsed[0] not in FIDELITIES or not keys.NAME_RE.match(parsed[1]):
            log.warning("ignored a liveliness token on %s", sample.key_expr)
            return None
        fidelity, worker = parsed
        if sample.kind == zenoh.SampleKind.DELETE:
            log.info("worker %s (%s) is gone", worker, fidelity)
            return WorkerGone(fidelity, worker, now)
        return WorkerAlive(fidelity, worker, now)

    def _drop(self, handle: int) -> None:
        """End a held query without a reply (its sender sees none and asks again)."""
        query = self._queries.pop(handle, None)
        if query is not None:
            query.drop()

    def _reply(self, handle: int, body: dict) -> None:
        query = self._queries.pop(handle, None)
        if query is not None:
            self._send(query, body)

    @staticmethod
    def _send(query: zenoh.Query, body: dict) -> None:
        try:
            try:
                data = encode(body)
            except ProtocolError as exc:  # e.g. a listing over 1 MiB
                body = {"ok": False, "code": "too_large", "error": f"{exc}; narrow the request"}
                data = encode(body)
            if body.get("ok"):
                query.reply(query.key_expr, data)
            else:
                query.reply_err(data)
        except Exception as exc:  # noqa: BLE001 - a reply to a vanished or hostile querier must not stop us
            log.warning("could not reply on %s: %s", query.key_expr, exc)
        finally:
            query.drop()
