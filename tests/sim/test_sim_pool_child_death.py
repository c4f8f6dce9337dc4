"""A pool process that dies mid-trial (the OOM killer, an operator's kill): the trial fails with that
reason as soon as the death is seen, not after `repeat_timeout` (600 s) of a worker that holds its lease
by heartbeats and walks nothing, and the runner serves the next trial with a fresh pool."""
from __future__ import annotations

import os
import signal
import threading
import time

import pytest

from simreal.broker.processes import pid_alive
from simreal.workers.sim.trial import SimTrialRunner
from simreal.workers.sim.worker import scenario_for_task

pytestmark = pytest.mark.slow

EXPERT = {"ankle_tilt.p": 0.1, "ankle_tilt.d": 0.05}


def test_a_pool_process_killed_midwalk_fails_the_trial_with_the_reason_and_the_next_trial_runs():
    # 60 s walks, ≈ 3–8 s of compute each: a kill 1 s after the start lands mid-walk
    long = scenario_for_task({"scenario": "ankle2d", "sequence": {"on_spot_s": 60.0, "forward_s": 0.0}})
    short = scenario_for_task({"scenario": "ankle2d", "sequence": {"on_spot_s": 0.1, "forward_s": 0.0}})
    # a timeout that ends the old wait well within the test, and a message that tells the two apart
    with SimTrialRunner(2, repeat_timeout=60.0) as runner:
        try:
            runner.run(short, EXPERT, repeats=2, seed=0)  # both processes started and idle: no kill mid-import
            pids = runner._get_pool().pids
            killer = threading.Timer(1.0, os.kill, (pids[0], signal.SIGKILL))  # a process this test started
            killer.start()
            with pytest.raises(RuntimeError, match=r"simulation process died mid-trial \(SIGKILL"):
                runner.run(long, EXPERT, repeats=2, seed=0)
            killer.join()
            out = runner.run("ankle2d", EXPERT, repeats=2, seed=1)  # a fresh pool serves the next trial
            assert out["repeats"] == 2 and not out["fell"]
            assert not any(pid_alive(p) for p in pids)  # the old pool's other process went with it
        finally:
            runner._terminate()  # the pool this test started, whatever happened above


def _waitable(pid: int) -> bool:
    """Dead, all its threads too, and not yet reaped: what the pool's exit-code check sees (a killed
    process's /proc state is Z while its other threads are still going)."""
    return os.waitid(os.P_PID, pid, os.WEXITED | os.WNOHANG | os.WNOWAIT) is not None


def test_a_pool_process_that_died_between_trials_does_not_fail_or_stall_the_next_trial():
    # multiprocessing.Pool's idle processes wait on a shared queue under one lock: the one killed while it
    # held the lock hung every later trial (1 in 6 runs here), and one not yet replaced failed the trial
    with SimTrialRunner(2, repeat_timeout=60.0) as runner:
        try:
            runner.run("ankle2d", EXPERT, repeats=2, seed=0)
            for k in range(3):
                victim = runner._get_pool().pids[k % 2]
                os.kill(victim, signal.SIGKILL)  # a process this test started, idle between trials
                while not _waitable(victim):
                    time.sleep(0.01)
                started = time.monotonic()
                out = runner.run("ankle2d", EXPERT, repeats=2, seed=1 + k)  # nothing of it was lost
                assert out["repeats"] == 2 and not out["fell"]
                assert time.monotonic() - started < 30.0  # not the 60 s repeat timeout
                assert victim not in runner._get_pool().pids  # replaced
        finally:
            runner._terminate()


def test_a_pool_process_that_dies_idle_during_a_trial_costs_that_trial_nothing():
    # 3 processes, 2 repeats: one of them holds no repeat. Before, any death in the pool failed the trial.
    long = scenario_for_task({"scenario": "ankle2d", "sequence": {"on_spot_s": 60.0, "forward_s": 0.0}})
    with SimTrialRunner(3, repeat_timeout=60.0) as runner:
        try:
            runner.run("ankle2d", EXPERT, repeats=3, seed=0)  # all three started, idle
            pool = runner._get_pool()
            idle = pool.pids[2]  # repeats go to the processes in order: the third takes none of two
            killed: list[float] = []

            def kill() -> None:
                os.kill(idle, signal.SIGKILL)  # a process this test started
                killed.append(time.monotonic())

            killer = threading.Timer(1.0, kill)  # the walks take 3–8 s
            killer.start()
            out = runner.run(long, EXPERT, repeats=2, seed=1)
            ended = time.monotonic()
            killer.join()
            assert killed and killed[0] < ended  # it died during the trial
            assert out["repeats"] == 2 and runner._get_pool() is pool  # the trial ran; the pool not restarted
            assert not pid_alive(idle) or _waitable(idle)
        finally:
            runner._terminate()
