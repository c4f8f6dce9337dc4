"""Start simreal processes on this machine (broker, function workers) and stop them by pid.

Used by `simreal bench broker` and the tests; any orchestrator (e.g. `simreal run`) may use it too.
Every process is a fresh interpreter (`python -m simreal.cli ...`), never a fork: a Zenoh session does
not survive fork (REFERENCE.md §9).
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from typing import Sequence

from simreal.broker.client import Client


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


def spawn(args: Sequence[str], log_path: str | None = None, env: dict | None = None) -> subprocess.Popen:
    """`simreal ARGS...` as a child process, its stderr to `log_path` (or discarded)."""
    err = open(log_path, "ab") if log_path else subprocess.DEVNULL
    try:
        return subprocess.Popen([sys.executable, "-m", "simreal.cli", *args], stdin=subprocess.DEVNULL,
                                stdout=subprocess.DEVNULL, stderr=err, env=env)
    finally:
        if log_path:
            err.close()


def start_broker(port: int, ledger: str, *extra: str, log_path: str | None = None) -> subprocess.Popen:
    return spawn(["broker", "--listen", endpoint(port), "--ledger", ledger, *extra], log_path)


def start_function_worker(port: int, *extra: str, log_path: str | None = None) -> subprocess.Popen:
    return spawn(["worker", "function", "--connect", endpoint(port), *extra], log_path)


def wait_workers(client: Client, count: int, timeout: float = 20.0, fidelity: str | None = None) -> None:
    """Until `count` workers (of `fidelity`) are alive at the broker."""
    deadline = time.monotonic() + timeout
    while True:
        alive = [w for w in client.status()["workers"] if w["alive"] and fidelity in (None, w["fidelity"])]
        if len(alive) >= count:
            return
        if time.monotonic() > deadline:
            raise TimeoutError(f"only {len(alive)} of {count} workers came up within {timeout} s")
        time.sleep(0.05)


def stop(procs: Sequence[subprocess.Popen], timeout: float = 5.0) -> None:
    """SIGCONT (in case it is frozen), SIGTERM, then SIGKILL what does not exit — only these pids."""
    for proc in procs:
        if proc.poll() is None:
            try:
                os.kill(proc.pid, signal.SIGCONT)
                proc.terminate()
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + timeout
    for proc in procs:
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
