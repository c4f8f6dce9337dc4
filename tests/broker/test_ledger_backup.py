"""`simreal trials backup --ledger PATH DEST` while the broker runs: the copy holds every commit, also those still
in the -wal file that a plain copy of ledger.sqlite misses, as one file; it refuses the ledger itself and a DEST
that is a ledger in use."""
from __future__ import annotations

import shutil
import sqlite3
import subprocess
import sys
from pathlib import Path

import pytest

from broker_cluster import STUDY
from simreal.broker.ledger import read_ledger
from simreal.broker.processes import wait_workers

pytestmark = pytest.mark.slow


def test_a_backup_of_a_running_brokers_ledger_holds_every_commit(cluster):
    cluster.start_broker()
    cluster.worker("--name", "fw-1")
    with cluster.client() as c:
        c.create_study("s", STUDY)
        wait_workers(c, 1)
        for x in (0.1, 0.5, 0.9):
            c.wait(c.submit("s", "sim", {"x1": x}), timeout=10)
        dest = cluster.tmp / "report" / "ledger.sqlite"
        dest.parent.mkdir()
        out = cluster.cli("trials", "backup", "--ledger", cluster.ledger, str(dest))
        assert out.returncode == 0 and out.stdout.strip() == f"ledger {cluster.ledger} copied to {dest} (3 trials)", out
        studies, trials = read_ledger(str(dest))
        assert set(studies) == {"s"} and sorted(t.state for t in trials) == ["done"] * 3
        assert not (dest.parent / "ledger.sqlite-wal").exists()  # one self-contained file
        # again, over the earlier copy, after one more trial
        c.wait(c.submit("s", "sim", {"x1": 0.3}), timeout=10)
        out = cluster.cli("trials", "backup", "--ledger", cluster.ledger, str(dest))
        assert out.returncode == 0 and "(4 trials)" in out.stdout, out
        assert len(read_ledger(str(dest))[1]) == 4
    out = cluster.cli("trials", "backup", "--ledger", cluster.ledger, cluster.ledger)
    assert out.returncode == 1 and out.stderr.strip().endswith("is the ledger itself"), out
    (dest.parent / "ledger.sqlite-wal").write_bytes(b"")  # a ledger in use there, or not closed cleanly
    out = cluster.cli("trials", "backup", "--ledger", cluster.ledger, str(dest))
    assert out.returncode == 1 and "a ledger in use or not closed cleanly" in out.stderr, out
    assert len(read_ledger(str(dest))[1]) == 4  # the earlier copy is untouched


def test_the_commits_still_in_the_wal_are_in_the_copy_and_not_in_a_plain_one(tmp_path: Path):
    ledger = tmp_path / "ledger.sqlite"
    shutil.copy(Path(__file__).parents[2] / "report" / "results" / "run_ankle2d" / "ledger.sqlite", ledger)
    total = len(read_ledger(str(ledger))[1])
    # a writer as the broker's (WAL, its checkpoints on a timer): the last 20 trials committed, not checkpointed
    db = sqlite3.connect(ledger, isolation_level=None)
    try:
        db.execute("PRAGMA journal_mode=WAL")
        db.execute("PRAGMA wal_autocheckpoint=0")
        (last,) = db.execute("SELECT MAX(seq) FROM trials").fetchone()
        tail = db.execute("SELECT * FROM trials WHERE seq > ?", (last - 20,)).fetchall()
        db.execute("DELETE FROM trials WHERE seq > ?", (last - 20,))
        db.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        db.executemany(f"INSERT INTO trials VALUES ({', '.join('?' * len(tail[0]))})", tail)
        shutil.copy(ledger, tmp_path / "plain.sqlite")  # `cp ledger.sqlite` with the broker up
        out = subprocess.run([sys.executable, "-m", "simreal.cli", "trials", "backup", "--ledger", str(ledger),
                              str(tmp_path / "copy.sqlite")], capture_output=True, text=True, timeout=60)
    finally:
        db.close()
    assert out.returncode == 0 and f"({total} trials)" in out.stdout, out
    assert len(read_ledger(str(tmp_path / "copy.sqlite"))[1]) == total
    assert len(read_ledger(str(tmp_path / "plain.sqlite"))[1]) == total - 20  # what the backup is for
