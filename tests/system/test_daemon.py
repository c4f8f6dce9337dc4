"""The optimizer daemon as a process of its own, with a broker and function workers, all on loopback.

- End to end on forrester: the daemon finishes, its recommendation is within 0.02 of f_hi's minimizer,
  both fidelities were used, and the sim workers were busy while the "robot" (a slow real-fidelity
  function worker) walked.
- Killed mid-study and started again: it continues from the ledger; no trial is run twice; the counts add up.
- The robot gate: where the simulations fall, no real trial is ever sent.
- The sim budget leaves the robot its iterations; the entropy criterion does not stop the study before
  `termination.min_real_trials` real trials; after the sim budget the criterion still sees the choice
  between the fidelities.
- No safe real point and no simulation left: the daemon stops and says why (it used to wait for ever).
- A pre-trial safety check that refuses every real candidate: the robot never walks; after
  MAX_REFUSALS_IN_A_ROW refusals with no result in between it stands down, and the study ends.
- A failed real trial that an operator retries: the daemon takes it back as pending (the robot gets no
  second trial meanwhile), tells its result and counts it once; a hand-submitted trial that fails changes
  no count; a daemon restarted on that ledger has the same state as the one that ran through.
- Restarted with a trial running where a done one walked (the same point twice): the running one stays
  pending in the optimizer.
- A real trial the operator abandons: its gains are not asked again until it is retried; a restart agrees.
"""
from __future__ import annotations

import json
import multiprocessing
import os
import signal
import subprocess
import time
from pathlib import Path

import pytest

from study_files import forrester_variant
from simreal.broker.client import Client
from simreal.broker.ledger import read_ledger
from simreal.broker.processes import endpoint, free_port, spawn, start_broker, start_function_worker, stop, wait_workers
from simreal.broker.worker_loop import TrialContext, TrialFailed
from simreal.cli.utilization import sim_idle_fraction_while_robot_busy
from simreal.optimizer.daemon import MAX_FAILURES_IN_A_ROW, MAX_REFUSALS_IN_A_ROW, OptimizerDaemon
from simreal.studies import load_study
from simreal.workers.sim.safety_check import CheckResult

FORRESTER_X_OPT = 0.757249
pytestmark = pytest.mark.slow


class System:
    def __init__(self, tmp: Path) -> None:
        self.tmp, self.port = tmp, free_port()
        self.endpoint = endpoint(self.port)
        self.procs: list[subprocess.Popen] = []

    def start(self, sims: int = 2, sim_delay: float = 1.0, real_delay: float = 3.0) -> None:
        self.procs.append(start_broker(self.port, str(self.tmp / "ledger.sqlite"), log_path=str(self.tmp / "b.log")))
        for i in range(sims):
            self.procs.append(start_function_worker(self.port, "--fidelity", "sim", "--delay", str(sim_delay),
                                                    "--name", f"sim-{i}", log_path=str(self.tmp / f"s{i}.log")))
        self.procs.append(start_function_worker(self.port, "--fidelity", "real", "--delay", str(real_delay),
                                                "--name", "robot", log_path=str(self.tmp / "r.log")))
        with Client(self.endpoint, timeout=20.0) as client:
            wait_workers(client, sims + 1)

    def optimize(self, study: str | Path, *extra: str) -> subprocess.Popen:
        proc = spawn(["optimize", str(study), "--connect", self.endpoint, "--out", str(self.tmp / "out"),
                      "--log-level", "INFO", *extra], log_path=str(self.tmp / "daemon.log"))
        self.procs.append(proc)
        return proc

    def result(self) -> dict:
        return json.loads((self.tmp / "out" / "result.json").read_text())

    def trials(self):
        _, trials = read_ledger(str(self.tmp / "ledger.sqlite"))
        return trials


@pytest.fixture
def system(tmp_path):
    s = System(tmp_path)
    yield s
    stop(s.procs)


def _wait(proc: subprocess.Popen, timeout: float, log: Path) -> None:
    try:
        assert proc.wait(timeout) == 0, log.read_text()[-3000:]
    except subprocess.TimeoutExpired:
        pytest.fail(f"the daemon did not finish in {timeout} s:\n{log.read_text()[-3000:]}")


def test_forrester_end_to_end(system):
    system.start()
    _wait(system.optimize("forrester"), 240, system.tmp / "daemon.log")
    result = system.result()
    assert result["stopped_by"] in ("entropy", "max_iterations")
    assert abs(result["recommendation"]["params"]["x1"] - FORRESTER_X_OPT) <= 0.02, result
    trials = system.trials()
    done = [t for t in trials if t.state == "done"]
    assert {t.fidelity for t in done} == {"sim", "real"}
    assert result["iterations"] == len(done)
    assert all(t.meta and "delta_h" in t.meta for t in trials), "every decision's numbers are in the ledger"
    idle = sim_idle_fraction_while_robot_busy(trials)
    print(f"sim workers idle while the robot walked: {idle:.1%}")
    assert idle is not None and idle < 0.25


def test_killed_daemon_resumes_without_repeating_a_trial(system):
    system.start(real_delay=0.3)
    first = system.optimize("forrester")
    deadline = time.monotonic() + 120
    while sum(t.state == "done" for t in system.trials()) < 12:
        assert first.poll() is None, (system.tmp / "daemon.log").read_text()[-3000:]
        assert time.monotonic() < deadline, "the daemon made no progress"
        time.sleep(0.2)
    os.kill(first.pid, signal.SIGKILL)
    first.wait()
    before = {t.trial_id: t for t in system.trials()}
    _wait(system.optimize("forrester"), 240, system.tmp / "daemon.log")
    trials = system.trials()
    # what was finished before the kill is unchanged, and nothing was submitted twice
    for t in trials:
        if t.trial_id in before and before[t.trial_id].state == "done":
            assert t.cost == before[t.trial_id].cost and len(t.attempts) == len(before[t.trial_id].attempts)
    points = [(t.fidelity, tuple(sorted(t.params.items()))) for t in trials]
    assert len(points) == len(set(points)), "a decision was submitted twice"
    assert all(len([a for a in t.attempts if a.get("outcome") == "done"]) <= 1 for t in trials)
    result = system.result()
    assert result["iterations"] == sum(t.state == "done" for t in trials)
    assert sum(sum(v.values()) for v in result["trials"].values()) == len(trials)
    assert "rebuilt forrester from the ledger" in (system.tmp / "daemon.log").read_text()


def test_the_robot_gate_sends_no_real_trial_where_the_simulations_fall(system, tmp_path):
    study = forrester_variant(
        tmp_path, "gate", ('function = "forrester"', 'function = "forrester"\nfall_region = { x1 = [0.85, 1.0] }'),
        ("max_fall_probability = 1.0", "max_fall_probability = 0.3"), ("max_iterations = 60", "max_iterations = 40"))
    system.start(real_delay=0.3)
    _wait(system.optimize(study), 240, system.tmp / "daemon.log")
    trials = system.trials()
    sim_falls = [t for t in trials if t.fidelity == "sim" and t.fell]
    real = [t for t in trials if t.fidelity == "real"]
    assert sim_falls, "the simulations explored the fall region"
    assert real, "the robot was used"
    assert all(t.params["x1"] < 0.85 for t in real), [t.params for t in real]
    assert not any(t.fell for t in real)


def test_once_the_sim_budget_is_spent_the_robot_gets_the_remaining_iterations(system, tmp_path):
    # The asynchronous schedule fills every sim slot at once and the robot walks only when its ΔH/w wins;
    # with a sim budget the iterations left after it are the robot's (the main job's 125 sim + 25 real).
    study = forrester_variant(tmp_path, "share", ("min_iterations = 20", "min_iterations = 14"),
                               ("max_iterations = 60", "max_iterations = 14\n\n[budget]\nmax_sim_trials = 6"))
    system.start(sim_delay=0.2, real_delay=0.3)
    _wait(system.optimize(study), 240, system.tmp / "daemon.log")
    trials = system.trials()
    done = {f: [t for t in trials if t.fidelity == f and t.state == "done"] for f in ("sim", "real")}
    assert len(done["sim"]) == 6 and len(done["real"]) == 8, {f: len(v) for f, v in done.items()}
    assert system.result()["stopped_by"] == "max_iterations"
    last_sim = max(t.created for t in done["sim"])
    assert sum(t.created > last_sim for t in done["real"]) >= 8 - 3  # most real trials after the sims ran out
    # After the sim budget the robot's asks still choose between the fidelities, and the stopping rule
    # records the ΔH of the choice (a simulation, once it is the better use of an iteration), not the walk's.
    costs = {"sim": 1.0, "real": 5.0}
    late = [t.meta for t in done["real"] if t.created > last_sim]  # asked with the sim budget spent
    assert late and all(set(m["gains"]) == {"sim", "real"} for m in late), late
    for m in late:
        assert m["choice"] == max(m["gains"], key=m["gains"].get)
        assert m["stop_value"] == pytest.approx(m["gains"][m["choice"]] * costs[m["choice"]])
    assert any(m["choice"] == "sim" and m["stop_value"] != pytest.approx(m["delta_h"]) for m in late), late


def test_the_entropy_criterion_waits_for_min_real_trials(system, tmp_path):
    # A threshold every filtered ΔH is below: without the floor the study stops once min_iterations (4)
    # trials are told, before the robot has walked three times.
    study = forrester_variant(tmp_path, "floor", ("threshold = 0.002", "threshold = 1e6"),
                               ("min_iterations = 20", "min_iterations = 4\nmin_real_trials = 3"),
                               ("max_iterations = 60", "max_iterations = 40\n\n[budget]\nmax_sim_trials = 6"))
    system.start(sim_delay=0.2, real_delay=0.3)
    _wait(system.optimize(study), 240, system.tmp / "daemon.log")
    done = [t for t in system.trials() if t.state == "done"]
    real = [t for t in done if t.fidelity == "real"]
    assert system.result()["stopped_by"] == "entropy"
    assert 3 <= len(real) and len(done) < 40, (len(real), len(done))


def test_a_study_with_no_safe_real_point_and_no_simulation_left_stops_and_says_why(system, tmp_path):
    # Every simulation falls, so the fall model shuts the robot out everywhere; once the sims are spent
    # nothing can change that, and the daemon must stop instead of waiting for ever.
    study = forrester_variant(
        tmp_path, "nowhere", ('function = "forrester"', 'function = "forrester"\nfall_region = { x1 = [0.0, 1.0] }'),
        ("max_fall_probability = 1.0", "max_fall_probability = 0.3"),
        ("max_iterations = 60", "max_iterations = 40\n\n[budget]\nmax_sim_trials = 8"))
    system.start(sim_delay=0.2, real_delay=0.3)
    _wait(system.optimize(study), 120, system.tmp / "daemon.log")
    trials = system.trials()
    assert system.result()["stopped_by"] == "no safe real candidate and no simulation left"
    assert [t.fidelity for t in trials] == ["sim"] * 8 and all(t.fell for t in trials)


class _RefuseAll:
    """A pre-trial check that refuses every candidate: the daemon's handling of refusals is the subject
    here (the check's own simulation is tested in tests/sim/test_safety_check.py)."""

    def __init__(self) -> None:
        self.asked: list[dict] = []

    def run(self, task, params: dict, seed: int) -> CheckResult:
        self.asked.append(params)
        return CheckResult(walks=2, falls=2, max_falls=0, costs=(1.0, 1.0), wall_seconds=0.0)


def test_a_robot_whose_every_candidate_is_refused_never_walks_and_the_study_ends(system, tmp_path):
    small_budget = ("max_iterations = 60", "max_iterations = 40\n\n[budget]\nmax_sim_trials = 8")
    study = load_study(forrester_variant(tmp_path, "refuse", small_budget))
    system.start(sim_delay=0.2, real_delay=0.3)
    check, deadline = _RefuseAll(), time.monotonic() + 120
    with Client(system.endpoint, timeout=20.0) as client:
        daemon = OptimizerDaemon(study, client, seed=0, out_dir=tmp_path / "out", check=check)
        result = daemon.run(stop_requested=lambda: time.monotonic() > deadline)
    assert result["stopped_by"] == "no safe real candidate and no simulation left", result
    trials = system.trials()
    assert [t.fidelity for t in trials] == ["sim"] * 8, "a refused candidate reached the robot"
    refused = result["refused_by_check"]
    assert len(refused) == len(check.asked) >= MAX_REFUSALS_IN_A_ROW
    # the last streak came after every simulation was told: ten refusals, then the robot stood down
    assert [r["told"] for r in refused[-MAX_REFUSALS_IN_A_ROW:]] == [8] * MAX_REFUSALS_IN_A_ROW
    assert sum(r["told"] == 8 for r in refused) == MAX_REFUSALS_IN_A_ROW
    assert json.loads((tmp_path / "out" / "result.json").read_text())["refused_by_check"] == refused


# ---------------------------------------------------------------------------------------- retried trials
HAND_FAILS = 0.123  # x1 of a hand-submitted trial that the scripted robot fails


def _scripted_robot(connect: str, delay: float) -> None:
    """A real-fidelity worker (a process of its own, started with spawn) that fails the first attempt of
    its first trial and of a trial at x1 = HAND_FAILS, as a robot that stood up leaning would, and walks
    forrester's f_hi otherwise. SIGTERM ends it and closes its session."""
    import threading

    from simreal.broker.worker_loop import serve
    from simreal.workers.function.worker import make_evaluate

    stop_event = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop_event.set())
    walk, seen = make_evaluate("forrester", delay), []

    def evaluate(ctx: TrialContext) -> dict:
        seen.append(ctx.trial_id)
        if ctx.attempt == 1 and (len(seen) == 1 or ctx.params["x1"] == HAND_FAILS):
            raise TrialFailed("the robot is not upright (scripted)")
        return walk(ctx)

    serve("real", evaluate, connect=connect, worker_name="robot", stop=stop_event)


def _feed(daemon: OptimizerDaemon, client: Client, cursor: int) -> int:
    """One event of `OptimizerDaemon.run`: take back retried trials, then handle the finished ones."""
    daemon.take_in_flight()
    for record in client.finished(daemon.study.name, after=cursor):
        cursor = max(cursor, record.finish_seq)
        daemon.handle_finished(record)
    return cursor


def _state(daemon: OptimizerDaemon) -> dict:
    """What a restarted daemon must agree on with one that ran through."""
    return {"told": [(t.x.round(12).tolist(), t.fidelity, t.y, t.fell) for t in daemon.opt.told],
            "opt_pending": sorted((x.round(12).tolist(), f) for x, f in daemon.opt.pending),
            "pending": sorted(daemon._pending), "counted": sorted(daemon._counted),
            "told_ids": sorted(daemon._told_ids), "submitted_by": dict(daemon._submitted_by),
            "spent": daemon._spent, "submitted": daemon._submitted, "falls": dict(daemon._falls),
            "interrupted": sorted(daemon._interrupted)}


def _robot_only(tmp_path: Path, name: str) -> Path:
    """Forrester with the robot alone: the daemon's asks are the robot's."""
    return forrester_variant(tmp_path, name,
                              ("[fidelities.sim]\ncost = 1.0", "[fidelities.sim]\nenabled = false\ncost = 1.0"))


def test_a_retried_trial_is_told_and_counted_once_and_a_restart_agrees(broker, tmp_path):
    study = load_study(_robot_only(tmp_path, "retry"))
    proc = multiprocessing.get_context("spawn").Process(target=_scripted_robot, args=(broker["endpoint"], 1.0))
    proc.start()
    broker["spawned"].append(proc)
    with Client(broker["endpoint"], timeout=20.0) as client:
        wait_workers(client, 1)
        workers = client.status()["workers"]
        daemon = OptimizerDaemon(study, client, seed=0)
        daemon.rebuild()
        daemon.schedule(workers)  # the robot's first trial
        [first] = [t.trial_id for t in client.trials(study=study.name)]
        assert client.wait(first, timeout=30).state == "failed"
        cursor = _feed(daemon, client, 0)
        assert daemon._submitted_by["real"] == 0 and not daemon._pending  # failed: its budget is free

        client.retry(first)  # the operator: `simreal trials retry`
        cursor = _feed(daemon, client, cursor)
        assert first in daemon._pending and daemon._submitted_by["real"] == 1, "the retried trial is pending again"
        daemon.schedule(workers)
        assert [t.trial_id for t in client.trials(study=study.name)] == [first], "a second real trial"
        assert client.wait(first, timeout=30).state == "done"
        cursor = _feed(daemon, client, cursor)
        assert daemon.opt.told and daemon.opt.told[-1].y == client.get(first).cost, "the retried result was lost"
        assert daemon._submitted_by["real"] == 1 and not daemon._pending

        # by hand: one that fails (never counted, so nothing to uncount), one that walks (told, not counted)
        hand = client.submit(study.name, "real", {"x1": HAND_FAILS})
        assert client.wait(hand, timeout=30).state == "failed"
        walked = client.submit(study.name, "real", {"x1": 0.3})
        assert client.wait(walked, timeout=30).state == "done"
        cursor = _feed(daemon, client, cursor)
        assert daemon._submitted_by["real"] == 1 and daemon._spent == study.fidelities["real"].cost
        assert len(daemon.opt.told) == 2

        restarted = OptimizerDaemon(study, client, seed=0)
        restarted.rebuild()
        assert _state(restarted) == _state(daemon)
        for record in client.finished(study.name):  # `run` replays the feed from 0 after the rebuild
            restarted.handle_finished(record)
        restarted.take_in_flight()
        assert _state(restarted) == _state(daemon)


def test_a_restart_keeps_a_trial_running_where_a_done_one_walked(broker, tmp_path):
    # The same point twice (the safe start walked again): the first walk is done, the second waits for the
    # robot. `tell` drops a pending point at the same place, so the rebuild must tell before it registers.
    study = load_study(_robot_only(tmp_path, "twice"))
    broker["procs"].append(start_function_worker(broker["port"], "--fidelity", "real", "--name", "robot",
                                                 "--max-trials", "1", log_path=str(tmp_path / "r.log")))
    with Client(broker["endpoint"], timeout=20.0) as client:
        ran_through = OptimizerDaemon(study, client, seed=0)
        ran_through.rebuild()
        first = client.submit(study.name, "real", {"x1": 0.4})
        assert client.wait(first, timeout=30).state == "done"
        again = client.submit(study.name, "real", {"x1": 0.4})  # queued: the robot worker served its one trial
        ran_through.take_in_flight()  # sees the second before it is told the first
        for record in client.finished(study.name):
            ran_through.handle_finished(record)
        restarted = OptimizerDaemon(study, client, seed=0)
        restarted.rebuild()
        assert client.get(again).state == "queued"
        for daemon in (ran_through, restarted):
            assert [t.x.tolist() for t in daemon.opt.told] == [[0.4]]
            assert [(x.tolist(), f) for x, f in daemon.opt.pending] == [([0.4], "real")], "the pending one was lost"
            assert list(daemon._pending) == [again]
        assert _state(restarted) == _state(ran_through)


# ---------------------------------------------------------------------------------------- the robot refuses
def _refusing_robot(connect: str, reason: str = "refused") -> None:
    """A real-fidelity worker (a process of its own, spawn) that refuses every trial before it moves, as the
    robot worker does with gains outside its limits, or (reason "fails") fails every one, as a robot that
    cannot stand up does. SIGTERM ends it and closes its session."""
    import threading

    from simreal.broker.worker_loop import serve
    from simreal.protocol.records import REFUSED_PREFIX

    stop_event = threading.Event()
    signal.signal(signal.SIGTERM, lambda *_: stop_event.set())

    def evaluate(ctx: TrialContext) -> dict:
        if reason == "fails":
            raise TrialFailed("the robot is not upright after standing up (scripted)")
        raise TrialFailed(f"{REFUSED_PREFIX}parameter x1 = {ctx.params['x1']} outside this robot's limit")

    serve("real", evaluate, connect=connect, worker_name="robot", stop=stop_event)


@pytest.mark.parametrize("reason", ["refused", "fails"])
def test_a_robot_that_refuses_or_fails_its_trials_stands_down_and_a_restart_agrees(broker, tmp_path, reason):
    # Refused: study bounds wider than the robot's limits, every real trial refused before it moved. Fails:
    # a robot that cannot stand up, and without an operator (--no-confirm) nobody looks. Either way the
    # daemon must not send the robot trial after trial: it stands down, and with no simulation left the
    # study ends, naming why.
    study = load_study(_robot_only(tmp_path, reason))
    proc = multiprocessing.get_context("spawn").Process(target=_refusing_robot, args=(broker["endpoint"], reason))
    proc.start()
    broker["spawned"].append(proc)
    deadline = time.monotonic() + 180
    n = MAX_REFUSALS_IN_A_ROW if reason == "refused" else MAX_FAILURES_IN_A_ROW
    with Client(broker["endpoint"], timeout=20.0) as client:
        wait_workers(client, 1)
        daemon = OptimizerDaemon(study, client, seed=0, out_dir=tmp_path / "out")
        result = daemon.run(stop_requested=lambda: time.monotonic() > deadline)
        trials = sorted(client.trials(study=study.name), key=lambda t: t.finish_seq)
        assert len(trials) == n and all(t.state == "failed" for t in trials), [t.state for t in trials]
        if reason == "refused":
            assert result["stopped_by"] == f"the robot refused the last {n} real trials", result
            assert all(t.refused_by_worker for t in trials)
            assert len(daemon.opt.refused) == n  # each one kept out of the safe set
        else:
            assert result["stopped_by"] == f"the robot's last {n} real trials failed", result
            assert not daemon.opt.refused  # a failure is no refusal: the safe set keeps nothing out for it
            assert daemon._robot_failures == [t.trial_id for t in trials]
            assert f"simreal trials retry {trials[-1].trial_id}" in (daemon._robot_waiting or "")

        restarted = OptimizerDaemon(study, client, seed=0)
        restarted.rebuild()
        assert (restarted._robot_refusals, len(restarted._robot_failures)) == \
            (daemon._robot_refusals, len(daemon._robot_failures))
        assert len(restarted.opt.refused) == len(daemon.opt.refused)
        assert restarted.stop_reason() is None and restarted._check_gave_up()  # it does not ask the robot again


def test_gains_the_operator_abandoned_are_not_sent_again_until_retried_and_a_restart_agrees(broker, tmp_path):
    # Before: the state was unchanged by an abandon, so the next decision sent the robot the very gains the
    # operator had just given up, under a new trial id.
    from simreal.optimizer.safety import REFUSED_RADIUS

    study = load_study(_robot_only(tmp_path, "abandon"))
    broker["procs"].append(start_function_worker(broker["port"], "--fidelity", "real", "--delay", "30",
                                                 "--name", "robot", log_path=str(tmp_path / "r.log")))
    with Client(broker["endpoint"], timeout=20.0) as client:
        wait_workers(client, 1)
        workers = client.status()["workers"]
        daemon = OptimizerDaemon(study, client, seed=0)
        daemon.rebuild()
        daemon.schedule(workers)
        [first] = [t.trial_id for t in client.trials(study=study.name)]
        x_first = client.get(first).params["x1"]
        _until(lambda: client.get(first).state == "running")
        client.abandon(first, reason="the robot fell off its stand")  # the operator: `simreal trials abandon`
        cursor = _feed(daemon, client, 0)
        assert not daemon._pending and len(daemon.opt.refused) == 1
        _until(lambda: client.status()["workers"][0]["current"] is None)  # the worker gave up the walk
        daemon.schedule(workers)
        [second] = [t.trial_id for t in client.trials(study=study.name) if t.trial_id != first]
        x_second = client.get(second).params["x1"]
        assert abs(x_second - x_first) > REFUSED_RADIUS, (x_first, x_second)

        restarted = OptimizerDaemon(study, client, seed=0)
        restarted.rebuild()
        assert [r.tolist() for r in restarted.opt.refused] == [r.tolist() for r in daemon.opt.refused]

        client.abandon(second)
        client.retry(first)  # the operator wants those gains walked after all
        cursor = _feed(daemon, client, cursor)
        assert first in daemon._pending and len(daemon.opt.refused) == 1  # first's ball went, second's came
        assert abs(float(daemon.opt.refused[0][0]) - x_second) < 1e-9
        restarted = OptimizerDaemon(study, client, seed=0)
        restarted.rebuild()
        assert [r.tolist() for r in restarted.opt.refused] == [r.tolist() for r in daemon.opt.refused]
        assert first in restarted._pending


def _until(predicate, timeout: float = 30.0) -> None:
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.05)


def test_while_the_robot_waits_for_a_sim_slot_the_same_state_is_not_asked_again_at_every_tick(system, tmp_path):
    # Before: each tick (0.5 s) asked MF-ES again and withdrew the answer, 20–60 % of a core beside the
    # robot's loop, for the same answer: the ask is a function of the told, pending and refused points.
    study = load_study(forrester_variant(tmp_path, "waits", ("[fidelities.real]\ncost = 5.0",
                                                              "[fidelities.real]\ncost = 500.0")))
    system.start(sims=1, sim_delay=60.0, real_delay=1.0)
    with Client(system.endpoint, timeout=20.0) as client:
        workers = client.status()["workers"]
        daemon = OptimizerDaemon(study, client, seed=0)
        daemon.rebuild()
        daemon.schedule(workers)  # a sim for the robot's moment, then the other sim slot
        assert sorted(p.fidelity for p in daemon._pending.values()) == ["sim", "sim"]
        asked = daemon.opt._decisions
        daemon.schedule(workers)  # no sim slot free: the robot's ask prefers a sim, withdrawn
        assert daemon.opt._decisions == asked + 1 and len(daemon._pending) == 2
        assert daemon._robot_waiting == "ΔH_real/w_real below the best sim's"
        for _ in range(3):
            daemon.schedule(workers)
        assert daemon.opt._decisions == asked + 1, "the same state was asked again"
        assert daemon._robot_waiting == "ΔH_real/w_real below the best sim's" and len(daemon._pending) == 2
        s = daemon.opt.ask(max_fall_probability=study.max_fall_probability)  # what a fresh ask says there
        assert s.fidelity == "sim"
        daemon.opt.withdraw(s)
        trial_id = next(iter(daemon._pending))
        client.abandon(trial_id)  # the state changes: asked again
        _feed(daemon, client, 0)
        daemon.schedule(workers)
        assert daemon.opt._decisions > asked + 2


def test_a_resume_with_changed_settings_names_each_change_and_one_without_says_nothing(broker, tmp_path, caplog):
    # Before, a study file edited between a run and its resume was used without a word (the broker refuses
    # only other bounds or another task).
    path = forrester_variant(tmp_path, "edited")
    sims = [{"fidelity": "sim", "alive": True}]  # free sim slots: the daemon submits, no worker needed
    with Client(broker["endpoint"], timeout=20.0) as client:
        first = OptimizerDaemon(load_study(path), client, seed=0)
        first.rebuild()
        first.schedule(sims)
        assert [bool(t.meta.get("settings")) for t in client.trials(study="edited")] == [True, False]
        same = OptimizerDaemon(load_study(path), client, seed=0)
        with caplog.at_level("WARNING", logger="simreal.optimizer.daemon"):
            same.rebuild()
        assert same.settings_changes == [] and "settings differ" not in caplog.text

        text = path.read_text().replace("max_iterations = 60", "max_iterations = 90")
        path.write_text(text.replace("noise_sim = 0.01", "noise_sim = 0.02"))
        edited = OptimizerDaemon(load_study(path), client, seed=0)
        with caplog.at_level("WARNING", logger="simreal.optimizer.daemon"):
            edited.rebuild()
        assert edited.settings_changes == ["model.noise_sim 0.01 → 0.02", "termination.max_iterations 60 → 90"]
        assert "termination.max_iterations 60 → 90" in caplog.text
        edited.schedule(sims * 2)  # a free slot more: its decision records the new settings, which the
        assert len(client.trials(study="edited")) == 3  # next resume compares with
        again = OptimizerDaemon(load_study(path), client, seed=0)
        again.rebuild()
        assert again.settings_changes == []
