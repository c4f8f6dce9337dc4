"""A sim trial submitted by hand to a study whose simulations are off is told, not the end of the study.

A hand-submitted trial is the daemon's to tell when it is done (README, "What happens when things go wrong"),
but with `fidelities.sim.enabled = false` the optimizer knew only the real fidelity and refused the sim point
(`ValueError: unknown fidelity 'sim'`): the daemon died when the trial was queued, and every restart died
again in its rebuild, since the ledger keeps the trial — the study could not be resumed at all. The GP is
defined on both fidelities (J_real = J_sim + ε), so the value is told; asks stay on the enabled fidelities.

A real broker and a function worker on loopback, stopped by pid.
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from simreal.broker.client import Client
from simreal.broker.processes import endpoint, free_port, start_broker, start_function_worker, stop, wait_workers
from simreal.optimizer.daemon import OptimizerDaemon
from simreal.studies import load_study


def _robot_only(tmp_path: Path) -> Path:
    text = (Path(__file__).parents[2] / "studies" / "forrester.toml").read_text()
    for old, new in (('name = "forrester"', 'name = "robotonly"'),
                     ("[fidelities.sim]\ncost = 1.0", "[fidelities.sim]\nenabled = false\ncost = 1.0")):
        assert old in text, old
        text = text.replace(old, new)
    path = tmp_path / "robotonly.toml"
    path.write_text(text)
    return path


def test_a_hand_submitted_sim_trial_is_told_live_and_after_a_restart(tmp_path):
    study = load_study(_robot_only(tmp_path))
    port = free_port()
    procs = [start_broker(port, str(tmp_path / "ledger.sqlite"), log_path=str(tmp_path / "b.log"))]
    try:
        procs.append(start_function_worker(port, "--fidelity", "sim", "--name", "sim-0",
                                           log_path=str(tmp_path / "s.log")))
        with Client(endpoint(port), timeout=20.0) as client:
            wait_workers(client, 1)
            live = OptimizerDaemon(study, client, seed=0)
            live.rebuild()
            hand = client.submit(study.name, "sim", {"x1": 0.25})  # `simreal trials submit --fidelity sim`
            live.take_in_flight()  # queued or running: held as pending
            done = client.wait(hand, timeout=30)
            assert done.state == "done"
            for record in client.finished(study.name):
                live.handle_finished(record)
            restarted = OptimizerDaemon(study, client, seed=0)
            restarted.rebuild()
            for daemon in (live, restarted):
                assert [(t.x.tolist(), t.fidelity, t.y) for t in daemon.opt.told] == [([0.25], "sim", done.cost)]
                assert not daemon._pending and not daemon.opt.pending
                assert daemon._submitted_by == {"sim": 0, "real": 0}, "a hand-submitted trial is never counted"
                # the sim value informs J_real through k_sim: the real posterior moved at x1 = 0.25
                _, var = daemon.opt.gp.posterior().mean_var(np.array([[0.25]]), 1.0)
                prior_var = study.model.sigma_sim ** 2 + study.model.sigma_error ** 2
                assert var[0] < prior_var - 0.5 * study.model.sigma_sim ** 2
                s = daemon.opt.ask(max_fall_probability=study.max_fall_probability)
                assert s.fidelity == "real" and set(s.gains) == {"real"}, "asks stay on the enabled fidelities"
    finally:
        stop(procs)
