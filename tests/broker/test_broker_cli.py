"""`simreal broker`: refuses a ledger it cannot use, and can join an existing Zenoh router (--connect)."""
from __future__ import annotations

import subprocess
import sys
import textwrap

import pytest

from broker_cluster import STUDY
from simreal.broker.processes import endpoint, free_port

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
    out = cluster.cli("broker", "--ledger", cluster.ledger, "--listen", endpoint(free_port()), timeout=20)
    assert out.returncode == 2 and f"in use by another broker (pid {cluster.broker.pid})" in out.stderr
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
