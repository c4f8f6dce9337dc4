"""The broker's shell: a Zenoh session (by default the router itself) around `Dispatch` and `Ledger`.

Zenoh callbacks only enqueue (REFERENCE.md §9: callbacks must not block and run one at a time); one
core thread takes each event, steps the state machine, commits the step's ledger writes, and only then
sends the step's replies. Events that arrive while one step commits are stepped together and share
one commit (group commit: still nothing is acknowledged before it is durable). A tick every `TICK`
seconds expires leases and held long-polls.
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
from simreal.broker.events import Reply, Request, Tick, WorkerAlive, WorkerGone
from simreal.broker.ledger import Ledger
from simreal.protocol import keys
from simreal.protocol.messages import FIDELITIES, ProtocolError, decode_request, encode

log = logging.getLogger("simreal.broker")
TICK = 0.05
BATCH = 64  # events per group commit


class Broker:
    def __init__(self, ledger_path: str, config: zenoh.Config, lease: float = 3.0, max_attempts: int = 3,
                 sync: str = "normal") -> None:
        self.ledger_path = ledger_path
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
        ledger = Ledger(self.ledger_path, sync=self.sync)
        studies, trials = ledger.load()
        self.dispatch.load(studies, trials, time.time())
        log.info("ledger %s: %d studies, %d trials", self.ledger_path, len(studies), len(trials))
        session = zenoh.open(self.config)
        try:
            queryable = session.declare_queryable(keys.RPC_ALL, self._on_query)
            alive = session.liveliness().declare_subscriber(keys.ALIVE_ALL, self._on_alive, history=True)
            self.ready.set()
            log.info("broker ready (pid %d)", os.getpid())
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
        instructions = [ins for event in events for ins in self.dispatch.handle(event)]
        ledger.apply(instructions)  # committed before anything is acknowledged
        for ins in instructions:
            if isinstance(ins, Reply):
                self._reply(ins.handle, ins.body)

    def _request(self, query: zenoh.Query, now: float) -> Request | None:
        op = keys.op_of(str(query.key_expr))
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            body = decode_request(op, payload)
        except ProtocolError as exc:
            log.warning("refused a request on %s: %s", query.key_expr, exc)
            self._send(query, {"ok": False, "code": "invalid", "error": str(exc)})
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
