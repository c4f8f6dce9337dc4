"""With user/password authentication on (REFERENCE.md §9), a client without credentials can neither
submit nor take trials; one with credentials can."""
from __future__ import annotations

import json
import os
import time
from pathlib import Path

import pytest

from broker_cluster import STUDY
from simreal.broker.client import BrokerUnavailable, Client
from simreal.broker.processes import stop

pytestmark = pytest.mark.slow


def _write(path, config: dict) -> str:
    path.write_text(json.dumps(config))  # JSON is JSON5
    return str(path)


def _has_tried_a_session(pid: int) -> bool:
    """Whether process `pid` has called zenoh.open: the Zenoh runtime's threads (app-N, net-N) start then,
    not at import; a Python thread's name does not reach the kernel's `comm`."""
    names = []
    for task in os.listdir(f"/proc/{pid}/task"):
        try:
            names.append(Path(f"/proc/{pid}/task/{task}/comm").read_text().strip())
        except FileNotFoundError:  # a thread that ended meanwhile
            pass
    return any(name.startswith(("app-", "net-")) for name in names)


def test_without_credentials_a_client_can_neither_submit_nor_take_trials(cluster):
    users = cluster.tmp / "users.txt"
    users.write_text("lab:s3cret\n")
    router = _write(cluster.tmp / "router.json5", {"transport": {"auth": {"usrpwd": {"dictionary_file": str(users)}}}})
    good = _write(cluster.tmp / "client.json5",
                  {"transport": {"auth": {"usrpwd": {"user": "lab", "password": "s3cret"}}}})
    wrong = _write(cluster.tmp / "wrong.json5",
                   {"transport": {"auth": {"usrpwd": {"user": "lab", "password": "guess"}}}})
    cluster.start_broker("--zenoh-config", router)

    with Client(cluster.endpoint, zenoh_config=good, timeout=15) as c:
        c.create_study("s", STUDY)
        tid = c.submit("s", "sim", {"x1": 0.5})

        for config in (None, wrong):
            with pytest.raises(BrokerUnavailable):
                Client(cluster.endpoint, zenoh_config=config, timeout=1.0)
        args = ["trials", "submit", "--study", "s", "--fidelity", "sim", "--params", "x1=0.1", "--timeout", "1",
                "--connect", cluster.endpoint]
        out = cluster.cli(*args)
        assert out.returncode == 1 and "cannot open a Zenoh session" in out.stderr

        intruders = [cluster.worker(), cluster.worker("--zenoh-config", wrong)]
        # First the evidence that they tried: a worker still starting up would be "refused" trivially.
        deadline = time.monotonic() + 30.0
        while not all(_has_tried_a_session(p.pid) for p in intruders):
            assert all(p.poll() is None for p in intruders), f"an intruder exited\n{cluster.logs_text()}"
            assert time.monotonic() < deadline, (
                f"the intruders did not try to open a Zenoh session within 30 s\n{cluster.logs_text()}")
            time.sleep(0.05)
        time.sleep(1.5)  # several refused retries (0.5 s apart at most); a session would have taken the trial
        assert c.get(tid).state == "queued"  # nobody without credentials took it
        assert all(p.poll() is None for p in intruders)  # they keep trying, harmlessly
        assert c.status()["workers"] == []
        assert len(c.trials("s")) == 1
        # Stopped, each says why it never served: no session opened (it would have returned from the retries).
        stop(intruders)
        for p in intruders:
            log = p.log_path.read_text()
            # a stop, not a failure, but with Zenoh's reason of the last refused try
            assert "stopped before a broker answered at tcp/127.0.0.1:" in log and "the last try: " in log, log
            assert "Traceback" not in log, log  # the user's error, in one line
        assert c.get(tid).state == "queued" and c.status()["workers"] == []

        cluster.worker("--zenoh-config", good)
        assert c.wait(tid, timeout=15).state == "done"
        out = cluster.cli(*args[:-4], "--zenoh-config", good, "--connect", cluster.endpoint, "--wait", "--json")
        assert out.returncode == 0, out.stderr
        assert json.loads(out.stdout)["state"] == "done"
