"""`simreal broker` and a ledger file it must not run on: read-only, corrupt, another program's database, a
newer simreal's, a second path to a ledger in use; its argument errors; a WAL checkpoint that fails.

The refusals run `simreal broker`'s own entry point in this process with SIGTERM as if it came at once (as
test_broker_cli.py does): without the check the broker opens the ledger and its session, stops and returns
0; with it, it returns 2 before any session is opened."""
from __future__ import annotations

import logging
import os
import sqlite3
import subprocess
import threading
import time
from pathlib import Path

import pytest

from simreal.broker import cli as broker_cli, ledger as ledger_module
from simreal.broker.events import Log, Persist, PersistStudy, Trial
from simreal.broker.ledger import Ledger
from simreal.broker.processes import endpoint, free_port
from simreal.cli.main import main


def _ledger_with_trials(path: Path, n: int = 300) -> None:
    """A closed ledger (its WAL checkpointed into the file) with n done trials and their events."""
    ledger = Ledger(str(path))
    ins: list = [PersistStudy("s", {"bounds": {"x1": [0.0, 1.0]}}, 0.0)]
    for i in range(1, n + 1):
        trial = Trial(f"t{i}", "s", "sim", {"x1": 0.5}, 1, 0, 0, "done", 1.0, i, cost=1.0, costs=[1.0],
                      finished=2.0, finish_seq=i)
        ins += [Persist(trial.record() | {"seq": i}), Log(trial.trial_id, "submitted", {"fidelity": "sim"}, 1.0),
                Log(trial.trial_id, "done", {"attempt": 1}, 2.0)]
    ledger.apply(ins)
    ledger.close()


def _broker(monkeypatch, caplog, *args: str) -> int:
    """`simreal broker ARGS` stopped at once; asserts that a refusal came before the broker was ready."""
    stopped = threading.Event()
    stopped.set()
    monkeypatch.setattr(broker_cli, "stop_on_signals", lambda: stopped)
    caplog.set_level(logging.INFO, "simreal.broker")
    code = main(["broker", "--listen", endpoint(free_port()), *args])
    assert code == 0 or not any("broker ready" in r.getMessage() for r in caplog.records)
    return code


def _read_only(path: Path) -> None:
    """Make `path` read-only for this process: chmod, or for root (whom chmod does not stop) chattr +i."""
    path.chmod(0o444)
    if os.geteuid() == 0 and subprocess.run(["chattr", "+i", str(path)], capture_output=True).returncode != 0:
        pytest.skip("running as root and chattr +i is not available here")


def test_a_read_only_ledger_is_refused_at_start(tmp_path, monkeypatch, capsys, caplog):
    """Before, a ledger file that was a ledger already but read-only let the broker start ("broker ready")
    and refuse every request that changed anything: a night of 'the ledger could not commit'."""
    path = tmp_path / "ledger.sqlite"
    _ledger_with_trials(path, 3)
    before = path.read_bytes()
    _read_only(path)
    try:
        assert _broker(monkeypatch, caplog, "--ledger", str(path)) == 2
    finally:
        if os.geteuid() == 0:
            subprocess.run(["chattr", "-i", str(path)], check=True)
    assert "readonly database" in capsys.readouterr().err
    assert path.read_bytes() == before


def _corrupt(path: Path) -> None:
    _ledger_with_trials(path)
    db = sqlite3.connect(str(path))
    page_size = db.execute("PRAGMA page_size").fetchone()[0]
    root = db.execute("SELECT rootpage FROM sqlite_master WHERE name = 'events'").fetchone()[0]
    db.close()
    with open(path, "r+b") as fh:  # the events table's root page: not read when the broker loads its state
        fh.seek((root - 1) * page_size + 8)
        fh.write(b"\xff" * 500)


def _foreign(path: Path) -> None:
    db = sqlite3.connect(str(path))
    db.executescript("CREATE TABLE measurements (t REAL, value REAL); INSERT INTO measurements VALUES (1, 2);")
    db.close()


def _newer(path: Path) -> None:
    _ledger_with_trials(path, 3)
    db = sqlite3.connect(str(path))
    db.execute("PRAGMA user_version = 1000")  # a schema this simreal cannot know
    db.close()


@pytest.mark.parametrize("make, says", [(_corrupt, "the file is corrupt"), (_foreign, "not a simreal ledger"),
                                        (_newer, "written by a newer simreal")], ids=["corrupt", "foreign", "newer"])
def test_a_ledger_the_broker_must_not_write_is_refused_and_left_as_it_is(tmp_path, monkeypatch, capsys, caplog,
                                                                            make, says):
    """Before, the broker ran on all three: on a corrupt ledger until a write met the damage (quick_check
    finds it in milliseconds, 10k trials included), and into another program's database it put its tables."""
    path = tmp_path / "ledger.sqlite"
    make(path)
    before = path.read_bytes()
    assert _broker(monkeypatch, caplog, "--ledger", str(path)) == 2
    err = capsys.readouterr().err
    assert f"error: ledger {path}: {says}" in err and "left as it is" in err, err
    assert path.read_bytes() == before
    assert not (tmp_path / "ledger.sqlite-wal").exists()


def test_a_ledger_written_before_its_schema_version_opens_and_is_stamped(tmp_path):
    path = tmp_path / "ledger.sqlite"
    _ledger_with_trials(path, 3)
    db = sqlite3.connect(str(path))
    db.execute("PRAGMA user_version = 0")  # as every ledger before the version was kept
    db.close()
    ledger = Ledger(str(path))
    assert len(ledger.load()[1]) == 3
    ledger.close()
    assert sqlite3.connect(str(path)).execute("PRAGMA user_version").fetchone()[0] == ledger_module.SCHEMA_VERSION


@pytest.mark.parametrize("args, says", [
    (("--ledger", ""), "--ledger '' is not a file path"),
    (("--ledger", ":memory:"), "--ledger ':memory:' is not a file path"),
    (("--ledger", "."), "--ledger . is a folder"),
    (("--lease", "nan"), "--lease must be a finite number > 0"),
    (("--lease", "inf"), "--lease must be a finite number > 0"),
    (("--log-level", "chatty"), "--log-level chatty: not a level"),
], ids=["empty-ledger", "memory-ledger", "folder-ledger", "nan-lease", "inf-lease", "log-level"])
def test_broker_argument_errors_are_refused_before_it_starts(tmp_path, monkeypatch, capsys, caplog, args, says):
    """Before: `--ledger ""` (an unset variable) ran the broker on a temporary database and `:memory:` in
    memory, keeping nothing; a NaN or infinite lease never expires (a frozen worker keeps its trial for
    ever); an unknown log level was a traceback; a folder failed in SQLite ("unable to open database file")."""
    monkeypatch.chdir(tmp_path)
    assert _broker(monkeypatch, caplog, *args) == 2
    assert says in capsys.readouterr().err
    assert not list(tmp_path.iterdir())  # no lock file, no ledger


@pytest.mark.slow
def test_a_second_broker_on_a_symlink_to_a_ledger_in_use_is_refused(cluster):
    """The lock was named after the path as given, so a second broker reached the same file through a
    symlink, took a lock of its own and ran: two writers handing out the same trials."""
    cluster.start_broker()
    with cluster.client() as c:
        c.create_study("s", {"bounds": {"x1": [0.0, 1.0]}, "task": {"function": "forrester"}})
    link = cluster.tmp / "link.sqlite"
    link.symlink_to(cluster.ledger)
    out = cluster.cli("broker", "--ledger", str(link), "--listen", endpoint(free_port()), timeout=20)
    assert out.returncode == 2 and f"in use by another broker (pid {cluster.broker.pid})" in out.stderr, out


class _FailingCheckpoints:
    """A connection of the checkpoint thread whose first `fail` checkpoints fail as on a full disk."""

    def __init__(self, db: sqlite3.Connection, fail: int, done: list[int]) -> None:
        self._db, self._fail, self._done = db, fail, done

    def execute(self, sql: str, *args: object) -> sqlite3.Cursor:
        if "wal_checkpoint" in sql:
            if self._fail > 0:
                self._fail -= 1
                raise sqlite3.OperationalError("database or disk is full")
            self._done.append(1)
        return self._db.execute(sql, *args)

    def close(self) -> None:
        self._db.close()


def test_the_checkpoint_thread_outlives_checkpoints_that_fail(tmp_path, monkeypatch, caplog):
    """Before, the first failed checkpoint (SQLITE_FULL, measured on a full tmpfs) ended the checkpoint
    thread for the rest of the run, and with autocheckpoint off the WAL grew with every commit."""
    done: list[int] = []
    connect = sqlite3.connect

    def connecting(*args: object, **kwargs: object) -> object:
        db = connect(*args, **kwargs)
        return _FailingCheckpoints(db, 3, done) if threading.current_thread().name == "checkpoint" else db

    monkeypatch.setattr(ledger_module, "CHECKPOINT_S", 0.02)
    monkeypatch.setattr(ledger_module.sqlite3, "connect", connecting)
    caplog.set_level(logging.INFO, "simreal.broker.ledger")
    ledger = Ledger(str(tmp_path / "ledger.sqlite"))
    try:
        ledger.apply([PersistStudy("s", {"bounds": {"x1": [0.0, 1.0]}}, 0.0)])
        deadline = time.monotonic() + 10
        while not done and time.monotonic() < deadline:
            time.sleep(0.02)
        assert done and ledger._checkpointer.is_alive()
    finally:
        ledger.close()
    warnings = [r.getMessage() for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and "database or disk is full" in warnings[0]  # once, not every 20 ms
    assert any("work again" in r.getMessage() for r in caplog.records)
