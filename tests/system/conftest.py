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
    # the workers before their broker, as `simreal run` stops them: a robot worker stopped with its broker gone
    # keeps re-delivering a walked result for 10 s (REAL_RESULT_PATIENCE) and was killed after stop()'s 5 s
    stop(env["procs"][1:])
    stop(env["procs"][:1])
