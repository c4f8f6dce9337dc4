"""The live display of `simreal run` on a stream whose reader is gone: a pipe whose reader exited
(`simreal run | tee` ended) or a terminal that hung up (an ssh session dropped under a disowned run).
The study is in the ledger and the logs, not on the screen: the display stops, the run goes on."""
from __future__ import annotations

import logging
import os

import pytest

from simreal.cli.progress import Display
from simreal.optimizer.daemon import Snapshot


def _snap(stopped_by: str | None = None) -> Snapshot:
    return Snapshot(study="ankle2d", counts={"sim": {"done": 3}, "real": {}}, workers=[], told=3,
                    falls={"sim": 0, "real": 0}, last_delta_h=0.5, filtered=0.4, threshold=0.04,
                    max_iterations=150, recommendation=None, elapsed_s=20.0, remaining_s=None,
                    stopped_by=stopped_by)


def _pipe():
    """A pipe to write to, and what ends its reader: writes then fail with EPIPE (Python ignores SIGPIPE)."""
    read, write = os.pipe()
    return os.fdopen(write, "w"), lambda: os.close(read)


def _terminal():
    """A pseudo-terminal to write to, and what hangs it up: writes then fail with EIO."""
    master, slave = os.openpty()
    return os.fdopen(slave, "w"), lambda: os.close(master)


@pytest.mark.parametrize("open_stream, tty", [(_pipe, False), (_terminal, True)])
def test_a_display_whose_reader_is_gone_stops_and_does_not_end_the_run(open_stream, tty, caplog):
    stream, cut = open_stream()
    try:
        display = Display(stream=stream, interval=0.0)
        assert display.tty is tty
        cut()
        with caplog.at_level(logging.WARNING, logger="simreal.progress"):
            display(_snap())  # before: BrokenPipeError / OSError(EIO) out of the daemon's loop
            display(_snap(stopped_by="entropy"))
        assert len(caplog.records) == 1 and "display" in caplog.records[0].getMessage()
    finally:
        try:
            stream.close()
        except OSError:
            pass  # its buffer cannot be flushed either


def test_a_working_display_writes_each_new_line_once():
    read, write = os.pipe()
    with os.fdopen(write, "w") as stream:
        display = Display(stream=stream, interval=0.0)
        display(_snap())
        display(_snap())  # the same line again: not repeated in a log
        display(_snap(stopped_by="entropy"))
    with os.fdopen(read) as reader:
        lines = reader.read().splitlines()
    assert len(lines) == 2 and lines[1].endswith("stopped: entropy"), lines


def test_a_notice_of_simreal_run_on_a_dead_stdout_goes_to_the_log(monkeypatch, caplog):
    """`simreal run`'s own lines mid-run (a restarted broker or sim worker) took the run down with the
    display's stream; they go to its log instead."""
    import sys

    from simreal.cli.run import notice

    stream, cut = _pipe()
    try:
        cut()
        monkeypatch.setattr(sys, "stdout", stream)
        with caplog.at_level(logging.WARNING, logger="simreal.run"):
            notice("simreal run: broker (broker) pid 1 exited with -9; started it again")
        assert [r.getMessage().split(" (stdout")[0] for r in caplog.records] == [
            "simreal run: broker (broker) pid 1 exited with -9; started it again"]
    finally:
        monkeypatch.undo()
        try:
            stream.close()
        except OSError:
            pass
