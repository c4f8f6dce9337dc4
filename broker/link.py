"""A client-side Zenoh session to the broker and one request/reply call over it.

REFERENCE.md §9: a client with no router raises on open at once (so opening is retried), a query whose
replier died returns zero replies and no error, and a router restart is healed by the session itself.
"""
from __future__ import annotations

import logging
import re
import threading
import time
from typing import Any

import zenoh

from simreal.broker.zconfig import client_config, connect_endpoints
from simreal.protocol import keys
from simreal.protocol.messages import ProtocolError, decode_reply, request

log = logging.getLogger("simreal.link")
WAIT_NOTICE_S = 5.0  # a session that has not opened for this long is said to be waiting (once)
# A session's handshake with a deadline: at most the time left, but not below MIN (a remote broker over TLS
# needs some), nor above Zenoh's own default.
MIN_OPEN_TIMEOUT_S, OPEN_TIMEOUT_S = 0.5, 10.0


class BrokerError(RuntimeError):
    """The broker refused a request; `code` says why (invalid, unknown_study, unknown_trial, conflict,
    invalid_state, refused, too_large)."""

    def __init__(self, code: str, message: str) -> None:
        super().__init__(message)
        self.code = code


class BrokerUnavailable(BrokerError, TimeoutError):
    """No reply from the broker within the timeout."""

    def __init__(self, message: str) -> None:
        super().__init__("unavailable", message)


class StoppedWaiting(BrokerUnavailable):
    """`stop` was set while no broker had answered yet: a stop, not a failure (a worker started before its
    broker and stopped again, a wrong port noticed by its operator)."""


def open_session(connect: Any, zenoh_config: str | None, deadline: float | None,
                 stop: threading.Event | None = None) -> zenoh.Session:
    """Open a client session, retrying until `deadline` (then BrokerUnavailable; None: forever) or until `stop`
    is set (then StoppedWaiting). Waiting for ever, it says once after WAIT_NOTICE_S that it is still waiting:
    a worker started before its broker is normal, one pointed at a wrong address or port would otherwise wait
    in silence."""
    where = ", ".join(connect_endpoints(connect))  # the argument, else $SIMREAL_CONNECT, else the default
    # A configuration Zenoh refuses (an endpoint not of the form tcp/HOST:PORT) never opens, however long the
    # wait: an error at once, not retried for ever as if the broker had not started yet.
    try:
        client_config(connect, zenoh_config)
    except zenoh.ZError as exc:
        raise BrokerError("config", f"Zenoh refuses the configuration to reach the broker at {where}: "
                                    f"{_zenoh_message(exc)}") from None
    config_error = None
    delay = 0.05
    started, noticed = time.monotonic(), False
    while True:
        # with a deadline, the handshake may not outlast it (Zenoh's own 10 s against a frozen broker)
        left = None if deadline is None else min(OPEN_TIMEOUT_S, max(MIN_OPEN_TIMEOUT_S, deadline - time.monotonic()))
        try:
            return zenoh.open(client_config(connect, zenoh_config, open_timeout=left))
        except zenoh.ZError as exc:
            config_error = exc
        if stop is not None and stop.is_set():
            last = f" (the last try: {plain_zenoh_error(config_error)})" if config_error is not None else ""
            raise StoppedWaiting(f"stopped before a broker answered at {where}{last}")
        if deadline is not None and time.monotonic() >= deadline:
            raise BrokerUnavailable(f"cannot open a Zenoh session to the broker at {where}: no broker answered "
                                    f"(is `simreal broker` running there? a wrong address or port?; Zenoh: "
                                    f"{plain_zenoh_error(config_error)})")
        if deadline is None and not noticed and time.monotonic() - started >= WAIT_NOTICE_S:
            log.warning("no broker answers at %s yet (not started yet, or a wrong address or port?); still "
                        "trying", where)
            noticed = True
        time.sleep(delay)
        delay = min(delay * 1.5, 0.5)


def _zenoh_message(error: Exception) -> str:
    """The message inside a Zenoh configuration error (`Json5Err(Message { msg: "..." ...`), without the Rust
    source locations."""
    found = re.search(r'msg: "(.*?)(?: at \S+\.rs:\d+\.?)?"', str(error))
    return found.group(1) if found else plain_zenoh_error(error)


def plain_zenoh_error(error: Exception | None) -> str:
    """Zenoh's error text without the Rust source locations in it (" at /root/.cargo/...rs:447.")."""
    return re.sub(r"\s+at \S+\.rs:\d+\.?", "", str(error)).strip()


def call_once(session: zenoh.Session, op: str, fields: dict, timeout: float) -> dict | None:
    """One query to the broker: its ok reply, None when no reply came, BrokerError for a refusal."""
    payload = request(op, **fields)
    for reply in session.get(keys.rpc(op), payload=payload, timeout=timeout):
        if reply.ok is not None:
            return decode_reply(reply.ok.payload.to_bytes())
        data = reply.err.payload.to_bytes()
        try:
            body = decode_reply(data)
        except ProtocolError:  # Zenoh's own error, e.g. b"Timeout"
            log.debug("no answer to %s: %r", op, data[:80])
            return None
        raise BrokerError(str(body.get("code", "error")), str(body.get("error", "refused")))
    return None


def call(session: zenoh.Session, op: str, fields: dict, timeout: float, hold: float = 0.0) -> dict:
    """`call_once` retried until `timeout`; `hold` is how long the broker may hold a long-poll."""
    deadline = time.monotonic() + timeout
    while True:
        remaining = deadline - time.monotonic()
        reply = call_once(session, op, fields, max(0.05, remaining) + hold)
        if reply is not None:
            return reply
        if time.monotonic() >= deadline:
            raise BrokerUnavailable(f"no reply from the broker to {op!r} within {timeout:.1f} s")
        time.sleep(0.05)
