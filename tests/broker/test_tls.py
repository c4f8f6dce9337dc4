"""TLS through `--zenoh-config` (REFERENCE.md §9): only a client that trusts the broker's CA gets in."""
from __future__ import annotations

import json
import shutil
import subprocess

import pytest

from broker_cluster import STUDY
from simreal.broker.client import BrokerUnavailable, Client

pytestmark = [pytest.mark.slow, pytest.mark.skipif(shutil.which("openssl") is None, reason="needs openssl")]


def _openssl(*args: str, cwd) -> None:
    subprocess.run(["openssl", *args], cwd=cwd, check=True, capture_output=True)


def _certificates(d) -> None:
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "ca.key", "-out", "ca.pem", "-days", "2",
             "-subj", "/CN=simreal-test-ca", cwd=d)
    _openssl("req", "-newkey", "rsa:2048", "-nodes", "-keyout", "server.key", "-out", "server.csr",
             "-subj", "/CN=127.0.0.1", cwd=d)
    (d / "san.ext").write_text("subjectAltName=IP:127.0.0.1\n")
    _openssl("x509", "-req", "-in", "server.csr", "-CA", "ca.pem", "-CAkey", "ca.key", "-CAcreateserial",
             "-out", "server.pem", "-days", "2", "-extfile", "san.ext", cwd=d)
    _openssl("req", "-x509", "-newkey", "rsa:2048", "-nodes", "-keyout", "other.key", "-out", "other.pem",
             "-days", "2", "-subj", "/CN=someone-else", cwd=d)


def _config(path, tls: dict) -> str:
    path.write_text(json.dumps({"transport": {"link": {"tls": tls}}}))
    return str(path)


def test_tls_admits_only_clients_that_trust_the_ca(cluster):
    d = cluster.tmp
    _certificates(d)
    router = _config(d / "router.json5", {"listen_certificate": str(d / "server.pem"),
                                          "listen_private_key": str(d / "server.key")})
    good = _config(d / "client.json5", {"root_ca_certificate": str(d / "ca.pem")})
    wrong = _config(d / "wrong.json5", {"root_ca_certificate": str(d / "other.pem")})
    tls = f"tls/127.0.0.1:{cluster.port}"
    cluster.spawn("broker", "--listen", tls, "--ledger", cluster.ledger, "--zenoh-config", router)

    with Client(tls, zenoh_config=good, timeout=15) as c:
        c.create_study("s", STUDY)
        tid = c.submit("s", "sim", {"x1": 0.5})
        for endpoint, config in ((tls, wrong), (cluster.endpoint, None)):  # untrusted CA; plain TCP
            with pytest.raises(BrokerUnavailable):
                Client(endpoint, zenoh_config=config, timeout=1.0)
        cluster.spawn("worker", "function", "--connect", tls, "--zenoh-config", good)
        assert c.wait(tid, timeout=15).state == "done"
