"""serve(): progress rides on heartbeats, cancellation reaches evaluate, interruptions and refusals."""
from __future__ import annotations

import threading
import time

import pytest

from broker_cluster import STUDY
from simreal.broker.worker_loop import TrialInterrupted, WorkerRefused, serve

pytestmark = pytest.mark.slow


def _serve_in_thread(cluster, fidelity, evaluate, name, **kwargs):
    stop = threading.Event()
    errors: list[BaseException] = []

    def target():
        try:
            serve(fidelity, evaluate, connect=cluster.endpoint, worker_name=name, stop=stop, heartbeat=0.1, **kwargs)
        except BaseException as exc:  # noqa: BLE001 - checked by the test
            errors.append(exc)

    thread = threading.Thread(target=target, name=f"serve-{name}", daemon=True)
    thread.start()
    return stop, thread, errors


class Serving:
    """serve() threads of one test. Whatever the test asserts, the fixture stops them all, and their Zenoh
    sessions with them, before the cluster stops the broker: none outlives its test to retry against a
    later test's broker and take its trials."""

    def __init__(self, cluster) -> None:
        self.cluster = cluster
        self.started: list[tuple[threading.Event, threading.Thread, list]] = []
        self.on_stop: list = []  # callables that unblock an evaluate the test holds (run first)

    def start(self, fidelity, evaluate, name, **kwargs):
        started = _serve_in_thread(self.cluster, fidelity, evaluate, name, **kwargs)
        self.started.append(started)
        return started

    def stop_all(self) -> None:
        for unblock in self.on_stop:
            unblock()
        for stop, _, _ in self.started:
            stop.set()
        for _, thread, _ in self.started:
            thread.join(15.0)
        alive = [thread.name for _, thread, _ in self.started if thread.is_alive()]
        assert not alive, f"serve() threads still running 15 s after their stop: {alive}"


@pytest.fixture
def serving(cluster):
    threads = Serving(cluster)
    yield threads  # torn down before `cluster`, which it depends on: the broker is still up
    threads.stop_all()


def _until(predicate, timeout=10.0):
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.02)


def test_progress_cancellation_interruption_and_refusal(cluster, serving):
    cluster.start_broker("--lease", "2")
    seen: dict[str, object] = {}
    release = threading.Event()
    serving.on_stop.append(release.set)

    def evaluate(ctx):
        seen["ctx"] = ctx
        if ctx.params["x1"] > 0.9:
            raise TrialInterrupted("the robot fell at 40%")
        ctx.progress(0.5, "halfway")
        seen["cancelled"] = ctx.cancelled.wait(10.0)
        release.wait(10.0)
        return {"cost": 1.0}

    threads = []
    with cluster.client() as c:
        c.create_study("s", STUDY)
        threads.append(serving.start("real", evaluate, "robot-1", on_ready=lambda: seen.setdefault("ready", 1)))
        tid = c.submit("s", "real", {"x1": 0.3}, repeats=4, seed=9)
        _until(lambda: any(w["progress"] == 0.5 and w["message"] == "halfway" for w in c.status()["workers"]))
        ctx = seen["ctx"]
        assert (ctx.trial_id, ctx.fidelity, ctx.repeats, ctx.seed, ctx.attempt) == (tid, "real", 4, 9, 1)
        assert ctx.bounds == {"x1": (0.0, 1.0)} and ctx.task == {"function": "forrester"} and seen["ready"] == 1

        threads.append(serving.start("real", evaluate, "robot-2"))
        _until(lambda: bool(threads[1][2]))
        assert isinstance(threads[1][2][0], WorkerRefused) and "robot-1" in str(threads[1][2][0])

        c.abandon(tid)
        _until(lambda: "cancelled" in seen)
        assert seen["cancelled"] is True
        release.set()
        assert c.get(tid).state == "abandoned" and c.get(tid).cost is None  # its late result was ignored

        tid2 = c.submit("s", "real", {"x1": 0.95})
        record = c.wait(tid2, timeout=10)
        assert record.state == "interrupted" and record.reasons == ["attempt 1 on robot-1: the robot fell at 40%"]
    for stop, thread, _ in threads:
        stop.set()
        thread.join(10)
        assert not thread.is_alive()


def test_a_worker_stopped_during_its_pull_releases_the_trial_it_gets_and_another_runs_it(cluster, serving):
    cluster.start_broker("--lease", "3")
    pulling = threading.Event()
    ran: list[str] = []

    def evaluate(ctx):
        ran.append(ctx.worker)
        return {"cost": 1.0}

    with cluster.client() as c:
        c.create_study("s", STUDY)
        stop, thread, errors = serving.start("real", evaluate, "robot-1", on_ready=pulling.set, pull_wait=5.0)
        assert pulling.wait(10.0)
        time.sleep(0.5)  # the pull is held by the broker now
        stop.set()  # Ctrl-C or SIGTERM while the pull waits
        tid = c.submit("s", "real", {"x1": 0.5})  # answers the held pull: the worker gets it with `stop` set
        thread.join(10.0)
        assert not thread.is_alive() and not errors
        assert ran == []  # the robot did not move
        record = c.get(tid)
        assert record.state == "queued" and record.reasons == []
        assert [(a["worker"], a["outcome"]) for a in record.attempts] == [
            ("robot-1", "released: the worker was stopped before it started the trial")]

        _until(lambda: c.status()["robot"] is None)  # robot-1's token is gone: the slot is free
        stop2, thread2, errors2 = serving.start("real", evaluate, "robot-2")
        record = c.wait(tid, timeout=10.0)
        assert record.state == "done" and ran == ["robot-2"]
        assert [(a["worker"], a["attempt"], a["outcome"]) for a in record.attempts] == [
            ("robot-1", 1, "released: the worker was stopped before it started the trial"), ("robot-2", 2, "done")]
    stop2.set()
    thread2.join(10.0)
    assert not thread2.is_alive() and not errors2


def test_an_evaluate_that_sees_the_stop_before_starting_hands_the_trial_back(cluster, serving):
    """The robot worker's own check (signal after the loop's check, before the walk): TrialNotStarted."""
    cluster.start_broker("--lease", "3")
    from simreal.broker.worker_loop import TrialNotStarted

    def evaluate(ctx):
        raise TrialNotStarted("the robot worker is stopping; the robot did not move")

    with cluster.client() as c:
        c.create_study("s", STUDY)
        tid = c.submit("s", "real", {"x1": 0.5})
        _, thread, errors = serving.start("real", evaluate, "robot-1")
        thread.join(10.0)
        assert not thread.is_alive() and not errors  # the worker left after handing it back
        record = c.get(tid)
        assert record.state == "queued" and record.reasons == []
        assert [(a["worker"], a["outcome"]) for a in record.attempts] == [
            ("robot-1", "released: the robot worker is stopping; the robot did not move")]


def test_a_simulation_its_worker_stops_midway_is_handed_back_uncounted_but_a_real_trial_is_not(cluster, serving):
    """Ctrl-C on a sim worker mid-trial: the attempt is released (three stops must not fail the trial); the
    same stop of a robot worker whose evaluate fails is a failure as before (the robot may have moved)."""
    cluster.start_broker("--lease", "3")
    started = {"sim": threading.Event(), "real": threading.Event()}

    def evaluate(ctx):
        started[ctx.fidelity].set()
        assert ctx.cancelled.wait(10.0)  # the heartbeat thread sets it once the worker is asked to stop
        raise RuntimeError("cancelled")  # what SimTrialRunner raises when it sees `cancelled`

    with cluster.client() as c:
        c.create_study("s", STUDY)
        tids = {}
        for round_ in range(3):  # three stops of three sim workers mid-trial: still queued, nothing counted
            tids["sim"] = tids.get("sim") or c.submit("s", "sim", {"x1": 0.5})
            started["sim"].clear()
            stop, thread, errors = serving.start("sim", evaluate, f"sim-{round_}")
            assert started["sim"].wait(10.0)
            stop.set()
            thread.join(10.0)
            assert not thread.is_alive() and not errors
        record = c.get(tids["sim"])
        assert record.state == "queued" and record.reasons == []
        assert [(a["worker"], a["outcome"]) for a in record.attempts] == [
            (f"sim-{k}", "released: the worker was stopped mid-simulation (cancelled)") for k in range(3)]
        done = serving.start("sim", lambda ctx: {"cost": 2.0}, "sim-3")
        assert c.wait(tids["sim"], timeout=10.0).cost == 2.0
        done[0].set()

        tids["real"] = c.submit("s", "real", {"x1": 0.5})
        stop, thread, errors = serving.start("real", evaluate, "robot-1")
        assert started["real"].wait(10.0)
        stop.set()
        thread.join(10.0)
        assert not thread.is_alive() and not errors
        record = c.get(tids["real"])
        assert record.state == "failed" and record.reasons == ["attempt 1 on robot-1: cancelled"]
