"""A worker whose broker stops answering says so once per outage, and again when it answers: it went on in
silence for minutes, which looked like a hang. The answers are given here (no session): call_once is the seam."""
from __future__ import annotations

import logging
import threading

from simreal.broker import worker_loop
from simreal.broker.worker_loop import _Worker


def test_an_outage_is_said_once_after_the_notice_time_and_its_end_once(monkeypatch, caplog) -> None:
    clock = [100.0]
    answers: list[dict | None] = [None, None, None, None, {"ok": True}, {"ok": True}, None]
    monkeypatch.setattr(worker_loop.time, "monotonic", lambda: clock[0])
    monkeypatch.setattr(worker_loop, "call_once", lambda *a, **k: answers.pop(0))
    worker = _Worker("sim", lambda ctx: {}, None, None, "w", None, threading.Event(), 0.5, 1.0)
    said = []
    with caplog.at_level(logging.WARNING, logger="simreal.worker"):
        for dt in (0.0, 4.0, 7.0, 9.0, 1.0, 1.0, 1.0):  # unanswered 0, 4, 11, 20 s; answered; answered; unanswered
            clock[0] += dt
            worker._call("next", {"worker": "w", "fidelity": "sim", "wait": 1.0})
            said.append([r.getMessage() for r in caplog.records])
            caplog.clear()
    assert said[:2] == [[], []]  # a restart's second or two is no news
    assert said[2] == ["the broker does not answer (for 11 s: restarting, or gone?); the sim worker w keeps trying"]
    assert said[3] == []  # once per outage
    assert said[4] == ["the broker answers again, after 21 s"] and said[5] == []
    assert said[6] == []  # a new outage starts its own count
