"""`simreal report DIR` on a ledger copied while the broker ran: with WAL, ledger.sqlite alone lacks the
commits still in ledger.sqlite-wal. The report cannot restore them, but it must say that the ledger is
behind result.json rather than show fewer results as the run's or blame a resumed run."""
from __future__ import annotations

import json
import shutil
import sqlite3
from pathlib import Path

from report_markdown import run_rows
from simreal.broker.ledger import read_ledger
from simreal.cli.main import main as simreal_main
from simreal.report.run_data import load_run

SHIPPED = Path(__file__).parents[2] / "report" / "results" / "run_ankle2d"


def test_a_ledger_copied_without_its_wal_is_named_behind_result_json(tmp_path: Path, capsys) -> None:
    live, run = tmp_path / "broker", tmp_path / "run"
    live.mkdir()
    run.mkdir()
    shutil.copy(SHIPPED / "ledger.sqlite", live / "ledger.sqlite")
    for name in ("study.toml", "result.json"):
        shutil.copy(SHIPPED / name, run / name)
    # The broker's writer (WAL, its own checkpoints off): the last 20 trials committed, not yet checkpointed.
    db = sqlite3.connect(live / "ledger.sqlite", isolation_level=None)
    try:
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA wal_autocheckpoint=0")
        (last,) = db.execute("SELECT MAX(seq) FROM trials").fetchone()
        tail = db.execute("SELECT * FROM trials WHERE seq > ?", (last - 20,)).fetchall()
        db.execute("DELETE FROM trials WHERE seq > ?", (last - 20,))
        db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        db.executemany(f"INSERT INTO trials VALUES ({', '.join('?' * len(tail[0]))})", tail)
        shutil.copy(live / "ledger.sqlite", run / "ledger.sqlite")  # `cp ledger.sqlite` with the broker up
    finally:
        db.close()
    told = json.loads((run / "result.json").read_text())["iterations"]
    _, trials = read_ledger(str(live / "ledger.sqlite"))  # read with its -wal: every result is there
    assert sum(t.state == "done" for t in trials) == told

    assert simreal_main(["report", str(run), "--no-walks"]) == 0
    capsys.readouterr()
    stopped = run_rows((run / "report.md").read_text())["stopped by"]
    n_copied = len(load_run(run).done)
    assert n_copied < told
    assert "older than result.json" in stopped and "-wal" in stopped, stopped
    assert f"{n_copied} results" in stopped and str(told) in stopped, stopped
    assert "resumed" not in stopped and "earlier stop" not in stopped, stopped

