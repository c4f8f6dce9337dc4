"""Fixtures of the system tests: a real broker on loopback."""
from __future__ import annotations

from typing import Any

import pytest

from simreal.broker.processes import endpoint, free_port, start_broker, stop


@pytest.fixture
def broker(tmp_path):
    """A broker of its own; `procs` and `spawned` are stopped by pid at the end."""
    port = free_port()
    env: dict[str, Any] = {"port": port, "endpoint": endpoint(port), "procs": [], "spawned": []}
    env["procs"].append(start_broker(port, str(tmp_path / "ledger.sqlite"), log_path=str(tmp_path / "b.log")))
    yield env
    for proc in env["spawned"]:
        proc.terminate()
        proc.join(10)
        if proc.is_alive():
            proc.kill()
            proc.join()
    stop(env["procs"])
