"""`simreal trials backup --ledger PATH DEST` while the broker runs: the copy holds every commit (also those still
in the -wal file, which a plain copy misses: tests/report/test_ledger_copy.py) as one file; it refuses the ledger
itself and a DEST that is a ledger in use."""
from __future__ import annotations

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

