"""`simreal report DIR` on a ledger copied while the broker ran: with WAL, ledger.sqlite alone lacks the
commits still in ledger.sqlite-wal. The report cannot restore them, but it must say that the ledger is
behind result.json rather than show fewer results as the run's or blame a resumed run."""
from __future__ import annotations

import contextlib
import json
import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

from report_markdown import run_rows
from simreal.broker.ledger import read_ledger
from simreal.cli.main import main as simreal_main
from simreal.report.run_data import load_run

SHIPPED = Path(__file__).parents[2] / "report" / "results" / "run_ankle2d"


@contextlib.contextmanager
def _wal_tail(ledger: Path, n: int):
    """A writer as the broker's (WAL, its checkpoints on a timer) whose last `n` trials are committed and not yet
    checkpointed, held open for the block: they are in ledger.sqlite-wal only."""
    db = sqlite3.connect(ledger, isolation_level=None)
    try:
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA wal_autocheckpoint=0")
        (last,) = db.execute("SELECT MAX(seq) FROM trials").fetchone()
        tail = db.execute("SELECT * FROM trials WHERE seq > ?", (last - n,)).fetchall()
        db.execute("DELETE FROM trials WHERE seq > ?", (last - n,))
        db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        db.executemany(f"INSERT INTO trials VALUES ({', '.join('?' * len(tail[0]))})", tail)
        yield
    finally:
        db.close()


def test_a_ledger_copied_without_its_wal_is_named_behind_result_json(tmp_path: Path, capsys) -> None:
    live, run = tmp_path / "broker", tmp_path / "run"
    live.mkdir()
    run.mkdir()
    shutil.copy(SHIPPED / "ledger.sqlite", live / "ledger.sqlite")
    for name in ("study.toml", "result.json"):
        shutil.copy(SHIPPED / name, run / name)
    with _wal_tail(live / "ledger.sqlite", 20):
        shutil.copy(live / "ledger.sqlite", run / "ledger.sqlite")  # `cp ledger.sqlite` with the broker up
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



def test_simreal_trials_backup_copies_the_commits_still_in_the_wal(tmp_path: Path) -> None:
    """What `simreal trials backup` is for: the broker running, its last commits in the -wal file only."""
    ledger = tmp_path / "ledger.sqlite"
    shutil.copy(SHIPPED / "ledger.sqlite", ledger)
    total = len(read_ledger(str(ledger))[1])
    with _wal_tail(ledger, 20):
        shutil.copy(ledger, tmp_path / "plain.sqlite")
        out = subprocess.run([sys.executable, "-m", "simreal.cli", "trials", "backup", "--ledger", str(ledger),
                              str(tmp_path / "copy.sqlite")], capture_output=True, text=True, timeout=60)
    assert out.returncode == 0 and f"({total} trials)" in out.stdout, out
    assert len(read_ledger(str(tmp_path / "copy.sqlite"))[1]) == total
    assert len(read_ledger(str(tmp_path / "plain.sqlite"))[1]) == total - 20
