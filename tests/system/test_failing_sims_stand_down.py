"""Simulations that fail every time do not keep an overnight study going for ever.

A failed trial frees its budget and tells the optimizer nothing, so the next ask, from the same state, is the
same point: a simulation that fails at some gains (PyBullet blowing up, a repeat that hangs) or sim workers that
cannot run the study's task were submitted again and again, three attempts each, and the study never ended
(told and the budget never moved). The sims now stand down after MAX_FAILURES_IN_A_ROW failures with none done
in between, as the robot does: a sims-only study ends naming why, one with a robot goes on with the robot alone,
and a daemon restarted on the ledger agrees.

A real broker on loopback and scripted workers of their own (spawn), stopped by pid.
"""
from __future__ import annotations

import multiprocessing
import signal
import time

import pytest

from study_files import forrester_variant
from simreal.broker.client import Client
from simreal.broker.processes import start_function_worker, wait_workers
from simreal.broker.worker_loop import TrialContext, TrialFailed
from simreal.optimizer.daemon import MAX_FAILURES_IN_A_ROW, OptimizerDaemon
from simreal.studies import load_study

pytestmark = pytest.mark.slow


def _failing_sim_worker(connect: str) -> None:
    """A sim worker whose every trial fails, as a simulation that blows up does. SIGTERM ends it and closes its
    session."""
    import threading

    from simreal.broker.worker_loop import serve

    stop_event = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop_event.set())

    def evaluate(ctx: TrialContext) -> dict:
        raise TrialFailed("the simulation blew up (scripted)")

    serve("sim", evaluate, connect=connect, worker_name="sim-broken", stop=stop_event)


def _start_failing_sims(broker: dict) -> None:
    proc = multiprocessing.get_context("spawn").Process(target=_failing_sim_worker, args=(broker["endpoint"],))
    proc.start()
    broker["spawned"].append(proc)


def test_a_study_whose_simulations_all_fail_ends_and_a_restart_agrees(broker, tmp_path):
    sims_only = ("[fidelities.real]\ncost = 5.0", "[fidelities.real]\nenabled = false\ncost = 5.0")
    study = load_study(forrester_variant(tmp_path, "simfails", sims_only))
    _start_failing_sims(broker)
    deadline = time.monotonic() + 90
    with Client(broker["endpoint"], timeout=20.0) as client:
        wait_workers(client, 1)
        daemon = OptimizerDaemon(study, client, seed=0, tick_s=0.2)
        result = daemon.run(stop_requested=lambda: time.monotonic() > deadline)
        trials = client.trials(study=study.name)
        # forrester's two sim slots (one worker + sim_slots_extra): one more may be in flight at the fifth failure
        assert MAX_FAILURES_IN_A_ROW <= len(trials) <= MAX_FAILURES_IN_A_ROW + 1, len(trials)
        assert all(t.state == "failed" for t in trials)
        assert result["stopped_by"] == f"the last {len(trials)} sim trials failed", result
        assert result["iterations"] == 0 and daemon._submitted_by["sim"] == 0

        restarted = OptimizerDaemon(study, client, seed=0)
        restarted.rebuild()
        assert restarted._sim_failures == daemon._sim_failures
        assert restarted.stop_reason() == result["stopped_by"], "a restart would submit the failing sims again"


def test_with_failing_simulations_the_robot_goes_on_alone(broker, tmp_path):
    budget = ("max_iterations = 60", "max_iterations = 60\n\n[budget]\nmax_real_trials = 3")
    study = load_study(forrester_variant(tmp_path, "simfailsrobot", budget))
    _start_failing_sims(broker)
    broker["procs"].append(start_function_worker(broker["port"], "--fidelity", "real", "--name", "robot",
                                                 log_path=str(tmp_path / "r.log")))
    deadline = time.monotonic() + 120
    with Client(broker["endpoint"], timeout=20.0) as client:
        wait_workers(client, 2)
        daemon = OptimizerDaemon(study, client, seed=0, tick_s=0.2)
        result = daemon.run(stop_requested=lambda: time.monotonic() > deadline)
        trials = client.trials(study=study.name)
        sims = [t for t in trials if t.fidelity == "sim"]
        real = [t for t in trials if t.fidelity == "real"]
        assert MAX_FAILURES_IN_A_ROW <= len(sims) <= MAX_FAILURES_IN_A_ROW + 1, len(sims)
        assert all(t.state == "failed" for t in sims)
        assert len(real) == 3 and all(t.state == "done" for t in real), [t.state for t in real]
        assert result["stopped_by"] == f"the last {len(sims)} sim trials failed", result
        assert result["iterations"] == 3
