"""A negative seed is refused up front, naming the seed: every ask seeds numpy with [seed, told, pending, ...],
which refuses a negative entry, so `MultiFidelityEntropySearch(seed=-1)` and `simreal optimize --seed -1` used
to fail at the first ask with numpy's bare "expected non-negative integer" (the daemon after registering its
study with the broker)."""
import argparse

import pytest

from simreal.optimizer import daemon_cli
from simreal.optimizer.api import MultiFidelityEntropySearch


@pytest.mark.parametrize("seed", [-1, -(2**40), 1.5])
def test_the_optimizer_refuses_a_seed_its_random_streams_cannot_take(seed):
    with pytest.raises(ValueError, match="seed must be an integer >= 0"):
        MultiFidelityEntropySearch([(0.0, 1.0)], seed=seed)


def test_a_large_seed_still_asks():
    assert MultiFidelityEntropySearch([(0.0, 1.0)], seed=2**40, n_starts=16).ask().fidelity in ("sim", "real")


def test_simreal_optimize_refuses_a_negative_seed_before_it_contacts_the_broker(monkeypatch, capsys):
    import simreal.broker.client

    def no_broker(*args, **kwargs):
        raise AssertionError("contacted the broker")

    monkeypatch.setattr(simreal.broker.client, "Client", no_broker)
    monkeypatch.setattr(daemon_cli, "stop_on_signals", no_broker)
    parser = argparse.ArgumentParser()
    daemon_cli.add_arguments(parser)
    assert daemon_cli.run(parser.parse_args(["forrester", "--seed", "-1"])) == 2
    assert "--seed must be ≥ 0" in capsys.readouterr().err
