"""Broker, workers and optimizer as separate "machines", connected only through the broker's endpoint.

Where this machine allows it (root with iproute2), two network namespaces joined by a veth pair stand
for two hosts: the broker listens on its host's address (10.213.37.1, a test host of our own, inside
namespaces this test makes and removes), and the workers and the optimizer on the other host reach it
only through `--connect tcp/10.213.37.1:PORT`. Elsewhere the roles use distinct loopback addresses
(the broker on 127.0.0.2, the clients connecting there).
"""
from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import uuid

import pytest

from simreal.broker.ledger import read_ledger

pytestmark = pytest.mark.slow

BROKER_IP, CLIENT_IP = "10.213.37.1", "10.213.37.2"


def _run(*argv: str) -> None:
    subprocess.run(argv, check=True, capture_output=True)


def _namespaces_work() -> bool:
    if os.geteuid() != 0 or shutil.which("ip") is None:
        return False
    name = f"srprobe{os.getpid()}"
    try:
        _run("ip", "netns", "add", name)
        _run("ip", "netns", "del", name)
        return True
    except (subprocess.CalledProcessError, OSError):
        return False


class Hosts:
    """Two network namespaces joined by a veth pair, removed at the end."""

    def __init__(self) -> None:
        tag = uuid.uuid4().hex[:6]
        self.broker_ns, self.client_ns = f"srb{tag}", f"src{tag}"
        veth_b, veth_c = f"vb{tag}", f"vc{tag}"
        for ns in (self.broker_ns, self.client_ns):
            _run("ip", "netns", "add", ns)
            _run("ip", "-n", ns, "link", "set", "lo", "up")
        _run("ip", "link", "add", veth_b, "netns", self.broker_ns, "type", "veth", "peer", "name", veth_c,
             "netns", self.client_ns)
        _run("ip", "-n", self.broker_ns, "addr", "add", f"{BROKER_IP}/24", "dev", veth_b)
        _run("ip", "-n", self.client_ns, "addr", "add", f"{CLIENT_IP}/24", "dev", veth_c)
        _run("ip", "-n", self.broker_ns, "link", "set", veth_b, "up")
        _run("ip", "-n", self.client_ns, "link", "set", veth_c, "up")

    def prefix(self, host: str) -> list[str]:
        return ["ip", "netns", "exec", self.broker_ns if host == "broker" else self.client_ns]

    def remove(self) -> None:
        for ns in (self.broker_ns, self.client_ns):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True)


@pytest.fixture
def hosts():
    if not _namespaces_work():
        yield None
        return
    h = Hosts()
    yield h
    h.remove()


def test_a_study_runs_across_hosts_through_the_endpoint_only(hosts, tmp_path):
    from simreal.broker.processes import free_port, stop

    port = free_port()
    if hosts is not None:
        listen, prefix = f"tcp/{BROKER_IP}:{port}", hosts.prefix
    else:
        listen, prefix = f"tcp/127.0.0.2:{port}", (lambda host: [])
    procs: list[subprocess.Popen] = []

    def start(host: str, name: str, *argv: str) -> subprocess.Popen:
        log = open(tmp_path / f"{name}.log", "wb")
        proc = subprocess.Popen([*prefix(host), sys.executable, "-m", "simreal.cli", *argv],
                                stdin=subprocess.DEVNULL, stdout=log, stderr=subprocess.STDOUT)
        log.close()
        procs.append(proc)
        return proc

    try:
        start("broker", "broker", "broker", "--listen", listen, "--ledger", str(tmp_path / "ledger.sqlite"))
        for i in range(2):
            start("client", f"sim-{i}", "worker", "function", "--fidelity", "sim", "--delay", "0.5",
                  "--connect", listen, "--name", f"sim-{i}")
        start("client", "robot", "worker", "function", "--fidelity", "real", "--delay", "1.0",
              "--connect", listen, "--name", "robot")
        daemon = start("client", "daemon", "optimize", "forrester", "--connect", listen, "--out",
                       str(tmp_path / "out"), "--timeout", "30")
        try:
            assert daemon.wait(300) == 0, (tmp_path / "daemon.log").read_text()[-3000:]
        except subprocess.TimeoutExpired:
            pytest.fail((tmp_path / "daemon.log").read_text()[-3000:])
        result = json.loads((tmp_path / "out" / "result.json").read_text())
        assert result["iterations"] > 0
        _, trials = read_ledger(str(tmp_path / "ledger.sqlite"))
        workers = {a["worker"] for t in trials for a in t.attempts}
        assert workers <= {"sim-0", "sim-1", "robot"} and "robot" in workers
        if hosts is not None:
            # the broker is not reachable from this (the default) namespace: the hosts really are apart
            probe = subprocess.run([sys.executable, "-m", "simreal.cli", "status", "--connect",
                                    f"tcp/127.0.0.1:{port}", "--timeout", "1"], capture_output=True, text=True)
            assert probe.returncode != 0
    finally:
        stop(procs)
