"""`simreal broker`: refuses a ledger it cannot use, can join an existing Zenoh router (--connect), and runs
its ledger at the SQLite synchronous level it is given (--sync)."""
from __future__ import annotations

import subprocess
import sys
import textwrap
import threading

import pytest

from broker_cluster import STUDY
from simreal.broker import cli as broker_cli, server
from simreal.broker.processes import endpoint, free_port
from simreal.cli.main import main

pytestmark = pytest.mark.slow

ROUTER = textwrap.dedent("""
    import json, signal, sys, threading, zenoh
    c = zenoh.Config()
    c.insert_json5("mode", '"router"')
    c.insert_json5("listen/endpoints", json.dumps([sys.argv[1]]))
    c.insert_json5("scouting/multicast/enabled", "false")
    stop = threading.Event()
    signal.signal(signal.SIGTERM, lambda *a: stop.set())
    with zenoh.open(c):
        stop.wait()
""")


def test_a_second_broker_on_the_same_ledger_and_a_garbage_ledger_are_refused(cluster):
    cluster.start_broker()
    with cluster.client() as c:
        c.create_study("s", STUDY)
    # its log says where it listens: what an operator checks after --listen tcp/0.0.0.0:7447
    assert f"broker ready (pid {cluster.broker.pid}) listening on {cluster.endpoint}\n" in cluster.logs_text()
    out = cluster.cli("broker", "--ledger", cluster.ledger, "--listen", endpoint(free_port()), timeout=20)
    assert out.returncode == 2 and f"in use by another broker (pid {cluster.broker.pid})" in out.stderr
    # its port in use: said without Zenoh's Rust source paths, and no new ledger left behind (it was made first)
    other = cluster.tmp / "other.sqlite"
    out = cluster.cli("broker", "--ledger", str(other), "--listen", cluster.endpoint, timeout=20)
    assert out.returncode == 2 and "Address already in use" in out.stderr and ".rs:" not in out.stderr, out.stderr
    assert not other.exists() and not (cluster.tmp / "other.sqlite-wal").exists()
    garbage = cluster.tmp / "garbage.sqlite"
    garbage.write_bytes(b"not a database" * 100)
    out = cluster.cli("broker", "--ledger", str(garbage), "--listen", endpoint(free_port()), timeout=20)
    assert out.returncode == 2 and "file is not a database" in out.stderr
    assert garbage.read_bytes() == b"not a database" * 100


def test_the_broker_joins_an_existing_router_with_connect(cluster):
    router = subprocess.Popen([sys.executable, "-c", ROUTER, cluster.endpoint], stderr=subprocess.DEVNULL)
    cluster.procs.append(router)
    cluster.spawn("broker", "--connect", cluster.endpoint, "--ledger", cluster.ledger)
    cluster.worker()
    with cluster.client() as c:
        c.create_study("s", STUDY)
        assert c.wait(c.submit("s", "sim", {"x1": 0.5}), timeout=15).state == "done"
        assert [w["alive"] for w in c.status()["workers"]] == [True]


@pytest.mark.parametrize("option, level", [((), 1), (("--sync", "normal"), 1), (("--sync", "full"), 2)],
                         ids=["default", "normal", "full"])
def test_the_broker_runs_its_ledger_at_the_synchronous_level_of_sync(tmp_path, monkeypatch, option, level):
    """README: the ledger commits with synchronous=NORMAL; against power loss `simreal broker --sync full`.
    PRAGMA synchronous belongs to a connection, so the broker runs here, in this process, through
    `simreal broker`'s own entry point; the ledger it opened tells its level when the broker closes it."""
    seen: list[int] = []

    class Recorded(server.Ledger):
        def close(self) -> None:
            seen.append(self._db.execute("PRAGMA synchronous").fetchone()[0])
            super().close()

    monkeypatch.setattr(server, "Ledger", Recorded)
    stopped = threading.Event()
    stopped.set()  # as if SIGTERM came at once: the broker opens its ledger and session, then stops
    monkeypatch.setattr(broker_cli, "stop_on_signals", lambda: stopped)
    ledger = tmp_path / "ledger.sqlite"
    assert main(["broker", "--listen", endpoint(free_port()), "--ledger", str(ledger), *option]) == 0
    assert seen == [level]  # 1 = NORMAL, 2 = FULL
    assert ledger.is_file()
