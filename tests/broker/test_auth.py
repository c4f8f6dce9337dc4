"""With user/password authentication on (REFERENCE.md §9), a client without credentials can neither
submit nor take trials; one with credentials can."""
from __future__ import annotations

import json
import time

import pytest

from broker_cluster import STUDY
from simreal.broker.client import BrokerUnavailable, Client

pytestmark = pytest.mark.slow


def _write(path, config: dict) -> str:
    path.write_text(json.dumps(config))  # JSON is JSON5
    return str(path)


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
        time.sleep(2.0)
        assert c.get(tid).state == "queued"  # nobody without credentials took it
        assert all(p.poll() is None for p in intruders)  # they keep trying, harmlessly
        assert c.status()["workers"] == []
        assert len(c.trials("s")) == 1

        cluster.worker("--zenoh-config", good)
        assert c.wait(tid, timeout=15).state == "done"
        out = cluster.cli(*args[:-4], "--zenoh-config", good, "--connect", cluster.endpoint, "--wait", "--json")
        assert out.returncode == 0, out.stderr
        assert json.loads(out.stdout)["state"] == "done"
