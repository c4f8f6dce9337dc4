"""The durable ledger: one SQLite file in WAL mode with studies, trials and an append-only event log.

Contract:
- `apply(instructions)` writes every `Persist`, `PersistStudy` and `Log` of one state-machine step in
  one transaction and commits it before it returns; the broker replies only after that. The broker's
  group commit does the same in parts: `begin()`, `write(...)` per event (each under a savepoint, so one
  event's failed write is undone alone), `commit()`, or `rollback()`. With WAL and
  `synchronous=NORMAL` a commit survives the death of the process (SIGKILL) — the case the tests
  stage; only a power loss or OS crash can drop the last commits (then use `--sync full`).
- `load()` returns what the state machine needs to resume: studies, trials (with attempts, results,
  reasons) in submission order.
- One writer: the broker's core thread. Other processes may read the file at any time (WAL).
- Checkpoints (the only fsyncs under `synchronous=NORMAL`) run on a thread of their own every
  `CHECKPOINT_S` seconds instead of inside a commit, so they do not stall a reply.

Tables: studies(name, spec, created); trials(seq, trial_id, study, fidelity, params, repeats, seed,
priority, state, attempts, cost, costs, fell, components, reasons, created, finished, finish_seq,
duration, meta) with JSON text for the structured columns; events(seq, time, trial_id, kind, detail).
`PRAGMA user_version` holds the schema version. Opening checks the file first (`_check`: SQLite's
quick_check, that it is a ledger, not a newer one) and writes nothing to one it refuses.
"""
from __future__ import annotations

import json
import logging
import os
import sqlite3
import threading
from typing import Iterable

from simreal.broker.events import Instruction, Log, Persist, PersistStudy, Trial

SCHEMA = """
CREATE TABLE IF NOT EXISTS studies (name TEXT PRIMARY KEY, spec TEXT NOT NULL, created REAL NOT NULL);
CREATE TABLE IF NOT EXISTS trials (
    seq INTEGER PRIMARY KEY, trial_id TEXT NOT NULL UNIQUE, study TEXT NOT NULL REFERENCES studies(name),
    fidelity TEXT NOT NULL, params TEXT NOT NULL, repeats INTEGER NOT NULL, seed INTEGER NOT NULL,
    priority INTEGER NOT NULL, state TEXT NOT NULL, attempts TEXT NOT NULL, cost REAL, costs TEXT,
    fell INTEGER, components TEXT, reasons TEXT NOT NULL, created REAL NOT NULL, finished REAL,
    finish_seq INTEGER NOT NULL DEFAULT 0, duration REAL, meta TEXT);
CREATE TABLE IF NOT EXISTS events (
    seq INTEGER PRIMARY KEY AUTOINCREMENT, time REAL NOT NULL, trial_id TEXT, kind TEXT NOT NULL,
    detail TEXT NOT NULL);
CREATE INDEX IF NOT EXISTS events_trial ON events(trial_id);
"""
_JSON_COLUMNS = ("params", "attempts", "costs", "components", "reasons", "meta")
_COLUMNS = ("seq", "trial_id", "study", "fidelity", "params", "repeats", "seed", "priority", "state", "attempts",
            "cost", "costs", "fell", "components", "reasons", "created", "finished", "finish_seq", "duration", "meta")
_UPSERT = (f"INSERT INTO trials ({', '.join(_COLUMNS)}) VALUES ({', '.join('?' * len(_COLUMNS))}) "
           f"ON CONFLICT(trial_id) DO UPDATE SET "
           + ", ".join(f"{c} = excluded.{c}" for c in _COLUMNS if c not in ("seq", "trial_id")))


CHECKPOINT_S = 0.5
# PRAGMA user_version of a ledger: the schema with `meta`; 0 on ledgers written before it was kept.
SCHEMA_VERSION = 2
_TABLES = {"studies", "trials", "events"}
log = logging.getLogger("simreal.broker.ledger")


def _check(db: sqlite3.Connection) -> None:
    """Refuse a file the broker must not write to, before anything is written: a database SQLite finds
    corrupt (a broker would start and fail or lose writes later), another program's database, or a ledger
    of a newer simreal. A file that is not SQLite at all raises "file is not a database" here."""
    problems = [row[0] for row in db.execute("PRAGMA quick_check(5)")]
    if problems != ["ok"]:
        raise sqlite3.DatabaseError(f"the file is corrupt ({'; '.join(problems)}); it was left as it is")
    tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    tables.discard("sqlite_sequence")
    if tables and not tables & _TABLES:
        raise sqlite3.DatabaseError(f"not a simreal ledger (its tables: {', '.join(sorted(tables))}); "
                                    f"it was left as it is")
    version = db.execute("PRAGMA user_version").fetchone()[0]
    if version > SCHEMA_VERSION:
        raise sqlite3.DatabaseError(f"written by a newer simreal (ledger schema {version}, this one knows "
                                    f"{SCHEMA_VERSION}); it was left as it is")


def _migrate(db: sqlite3.Connection) -> None:
    """Bring a ledger written by an older simreal up to this schema (columns are only ever added)."""
    columns = {row[1] for row in db.execute("PRAGMA table_info(trials)")}
    if "meta" not in columns:
        db.execute("ALTER TABLE trials ADD COLUMN meta TEXT")
    # Also the start's write probe: a ledger that exists but cannot be written (a read-only file) would
    # otherwise let the broker start and refuse every request.
    db.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")


def _load(db: sqlite3.Connection) -> tuple[dict[str, dict], list[Trial]]:
    studies = {name: json.loads(spec) for name, spec in db.execute("SELECT name, spec FROM studies")}
    trials = []
    present = {row[1] for row in db.execute("PRAGMA table_info(trials)")}
    columns = [c for c in _COLUMNS if c in present]  # a read-only look at an older ledger lacks `meta`
    for row in db.execute(f"SELECT {', '.join(columns)} FROM trials ORDER BY seq"):
        data = dict.fromkeys(_COLUMNS) | dict(zip(columns, row))
        for column in _JSON_COLUMNS:
            data[column] = json.loads(data[column]) if data[column] is not None else None
        data["fell"] = None if data["fell"] is None else bool(data["fell"])
        data["reasons"] = data["reasons"] or []
        data["meta"] = data["meta"] or {}
        trials.append(Trial(**data))
    return studies, trials


def read_ledger(path: str) -> tuple[dict[str, dict], list[Trial]]:
    """Studies and trials of a ledger file, opened read-only (the broker may be running or not).

    A ledger that a starting broker has created but not yet given its tables reads as empty."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no ledger at {path}")
    db = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        tables = {row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
        if not {"studies", "trials"} <= tables:
            return {}, []
        return _load(db)
    finally:
        db.close()


def copy_ledger(path: str, dest: str) -> int:
    """Copy the ledger at `path` to `dest` as one self-contained file, while its broker runs or not (SQLite's
    online backup of the last commit, WAL included; a plain `cp` of ledger.sqlite misses the commits still in
    its -wal file). Written beside `dest` and renamed, so a reader never sees half a copy. Returns the trials
    copied. Refuses the ledger itself and a `dest` with -wal/-shm files (a ledger in use, or not closed: the old
    WAL would be replayed into the copy)."""
    if not os.path.isfile(path):
        raise FileNotFoundError(f"no ledger at {path}")
    if os.path.exists(dest) and os.path.samefile(path, dest):
        raise ValueError(f"{dest} is the ledger itself")
    busy = [dest + end for end in ("-wal", "-shm") if os.path.exists(dest + end)]
    if busy:
        raise ValueError(f"{dest} has {' and '.join(busy)}: a ledger in use or not closed cleanly; copy elsewhere")
    tmp = f"{dest}.tmp{os.getpid()}"
    source = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        copy = sqlite3.connect(tmp)
        try:
            source.backup(copy)
            copy.execute("PRAGMA journal_mode=DELETE")  # one file: no -wal beside the copy
            trials = copy.execute("SELECT count(*) FROM trials").fetchone()[0] if "trials" in {
                row[0] for row in copy.execute("SELECT name FROM sqlite_master WHERE type = 'table'")} else 0
        finally:
            copy.close()
        os.replace(tmp, dest)
    finally:
        source.close()
        if os.path.exists(tmp):
            os.remove(tmp)
    return int(trials)


class Ledger:
    def __init__(self, path: str, sync: str = "normal") -> None:
        self.path = path
        self._db = sqlite3.connect(path, check_same_thread=False, isolation_level=None)
        try:
            _check(self._db)
        except BaseException:
            self._db.close()
            raise
        self._db.execute("PRAGMA journal_mode=WAL")
        self._db.execute(f"PRAGMA synchronous={'FULL' if sync == 'full' else 'NORMAL'}")
        self._db.execute("PRAGMA foreign_keys=ON")
        self._db.execute("PRAGMA wal_autocheckpoint=0")
        self._db.executescript(SCHEMA)
        _migrate(self._db)
        self._closing = threading.Event()
        self._checkpointer = threading.Thread(target=self._checkpoint_loop, name="checkpoint", daemon=True)
        self._checkpointer.start()

    def _checkpoint_loop(self) -> None:
        db = sqlite3.connect(self.path, isolation_level=None)
        failing = False
        try:
            while not self._closing.wait(CHECKPOINT_S):
                # A checkpoint that fails (the disk full) must not end this thread: with autocheckpoint off,
                # the WAL would then grow for the rest of the run. Logged once per spell of failures.
                try:
                    db.execute("PRAGMA wal_checkpoint(PASSIVE)")
                except sqlite3.Error as exc:
                    if not failing:
                        log.warning("WAL checkpoint failed (retried every %g s): %s", CHECKPOINT_S, exc)
                    failing = True
                    continue
                if failing:
                    log.info("WAL checkpoints work again")
                failing = False
        finally:
            db.close()

    def close(self) -> None:
        self._closing.set()
        self._checkpointer.join()
        self._db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        self._db.close()

    def load(self) -> tuple[dict[str, dict], list[Trial]]:
        return _load(self._db)

    def apply(self, instructions: Iterable[Instruction]) -> None:
        """Write one step's changes in one transaction; commit before returning."""
        self.begin()
        try:
            self.write(instructions)
            self.commit()
        except BaseException:
            self.rollback()
            raise

    # The broker's group commit: begin(), write() once per event, commit(); rollback() if that fails.
    def begin(self) -> None:
        self._db.execute("BEGIN")

    def write(self, instructions: Iterable[Instruction]) -> None:
        """Inside begin()/commit(): write one event's changes, all or nothing (a savepoint), so that an
        event whose data cannot be stored is undone alone and the others of the transaction stand."""
        rows, studies, events = [], [], []
        for ins in instructions:  # serialised first: json.dumps is what raises on data it cannot write
            if isinstance(ins, Persist):
                rows.append(self._row(ins.row))
            elif isinstance(ins, PersistStudy):
                studies.append((ins.name, json.dumps(ins.spec, sort_keys=True), ins.created))
            elif isinstance(ins, Log):
                events.append((ins.time, ins.trial_id, ins.kind, json.dumps(ins.detail)))
        if not (rows or studies or events):
            return
        db = self._db
        db.execute("SAVEPOINT event")
        try:
            db.executemany("INSERT INTO studies (name, spec, created) VALUES (?, ?, ?)", studies)
            db.executemany(_UPSERT, rows)
            db.executemany("INSERT INTO events (time, trial_id, kind, detail) VALUES (?, ?, ?, ?)", events)
        except BaseException:
            db.execute("ROLLBACK TO event")
            raise
        finally:
            db.execute("RELEASE event")

    def commit(self) -> None:
        self._db.execute("COMMIT")

    def rollback(self) -> None:
        if self._db.in_transaction:
            self._db.execute("ROLLBACK")

    @property
    def in_transaction(self) -> bool:
        return self._db.in_transaction

    @staticmethod
    def _row(record: dict) -> tuple:
        values = []
        for column in _COLUMNS:
            value = record.get(column)
            if column in _JSON_COLUMNS and value is not None:
                value = json.dumps(value)
            elif column == "fell" and value is not None:
                value = int(value)
            values.append(value)
        return tuple(values)

    def events(self, trial_id: str | None = None, kind: str | None = None) -> list[dict]:
        sql, args = "SELECT seq, time, trial_id, kind, detail FROM events WHERE 1=1", []
        if trial_id is not None:
            sql, args = sql + " AND trial_id = ?", args + [trial_id]
        if kind is not None:
            sql, args = sql + " AND kind = ?", args + [kind]
        return [{"seq": s, "time": t, "trial_id": tid, "kind": k, "detail": json.loads(d)}
                for s, t, tid, k, d in self._db.execute(sql + " ORDER BY seq", args)]
