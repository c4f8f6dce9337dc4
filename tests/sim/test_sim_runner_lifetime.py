"""A sim trial always ends: a walk sequence that would never end is refused, a cancel stops a walk in one
process mid-walk, and the pool's processes do not outlive a worker killed hard (SIGKILL) mid-walk."""
from __future__ import annotations

import dataclasses
import os
import signal
import subprocess
import sys
import threading
import time

import pytest

from simreal.broker.processes import pid_alive
from simreal.broker.worker_loop import TrialFailed
from simreal.workers.gait.scenarios import Scenario
from simreal.workers.gait.sequence import MAX_PHASE_S, WalkSequence
from simreal.workers.sim.trial import SimTrialRunner
from simreal.workers.sim.worker import scenario_for_task

EXPERT = {"ankle_tilt.p": 0.1, "ankle_tilt.d": 0.05}


@pytest.mark.parametrize("changes", [{"forward_s": float("inf")}, {"on_spot_s": float("nan")},
                                     {"forward_s": 1e9}, {"on_spot_s": -1.0}, {"forward_speed": float("nan")}])
def test_a_walk_that_would_never_end_is_refused(changes):
    with pytest.raises(ValueError, match="must be a number"):
        WalkSequence(**changes)
    with pytest.raises(TrialFailed, match="task 'sequence'"):  # the sim worker fails that trial at once
        scenario_for_task({"scenario": "ankle2d", "sequence": changes})
    assert WalkSequence(on_spot_s=MAX_PHASE_S, forward_s=0.0).duration == MAX_PHASE_S


def test_a_cancel_stops_a_walk_in_one_process_midway():
    scenario = scenario_for_task({"scenario": "ankle2d", "sequence": {"on_spot_s": 60.0, "forward_s": 0.0}})
    cancelled = threading.Event()
    threading.Timer(1.0, cancelled.set).start()
    t0 = time.monotonic()
    with SimTrialRunner(1) as runner, pytest.raises(RuntimeError, match="cancelled"):
        runner.run(scenario, EXPERT, repeats=1, seed=0, cancelled=cancelled)
    assert time.monotonic() - t0 < 20.0  # not the 60 s walk (≈ 3–8 s of compute on this machine)


def test_a_cancelled_trial_in_the_pool_leaves_no_temporary_folder():
    import glob
    import tempfile

    pattern = f"{tempfile.gettempdir()}/simreal_urdf_*"
    before = set(glob.glob(pattern))
    scenario = scenario_for_task({"scenario": "ankle2d", "sequence": {"on_spot_s": 60.0, "forward_s": 0.0}})
    cancelled = threading.Event()
    threading.Timer(3.0, cancelled.set).start()  # both repeats walking in the pool: terminated
    with SimTrialRunner(2) as runner, pytest.raises(RuntimeError, match="cancelled"):
        runner.run(scenario, EXPERT, repeats=2, seed=0, cancelled=cancelled)
    assert set(glob.glob(pattern)) - before == set()


CHILD = """
import sys, threading
from simreal.workers.sim.trial import SimTrialRunner
from simreal.workers.sim.worker import scenario_for_task
scenario = scenario_for_task({"scenario": "ankle2d", "sequence": {"on_spot_s": 250.0, "forward_s": 0.0}})
runner = SimTrialRunner(2)
pool = runner._get_pool()
print(" ".join(str(p) for p in pool.pids), flush=True)
runner.run(scenario, {"ankle_tilt.p": 0.1, "ankle_tilt.d": 0.05}, repeats=2, seed=0)
"""


def test_the_pool_does_not_outlive_a_worker_killed_hard_midwalk():
    proc = subprocess.Popen([sys.executable, "-c", CHILD], stdout=subprocess.PIPE, text=True)
    pool_pids: list[int] = []
    try:
        pool_pids = [int(p) for p in proc.stdout.readline().split()]
        assert len(pool_pids) == 2
        time.sleep(3.0)  # both repeats are walking their 250 s now
        assert all(pid_alive(p) for p in pool_pids)
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(10)
        deadline = time.monotonic() + 10.0
        while any(pid_alive(p) for p in pool_pids) and time.monotonic() < deadline:
            time.sleep(0.1)
        assert not any(pid_alive(p) for p in pool_pids), "pool processes walk on without their worker"
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait(10)
        proc.stdout.close()
        for pid in pool_pids:  # only the processes this test started
            if pid_alive(pid):
                os.kill(pid, signal.SIGKILL)


@dataclasses.dataclass(frozen=True)
class _OneRepeatRaises(Scenario):
    """ankle2d whose first repeat to start in a pool process raises (a marker file decides which)."""

    marker: str = ""
    parent: int = 0

    def gait_config(self):
        if os.getpid() != self.parent:
            try:
                os.close(os.open(self.marker, os.O_CREAT | os.O_EXCL))
            except FileExistsError:
                pass
            else:
                raise RuntimeError("this repeat raises")
        return super().gait_config()


def test_a_repeat_that_raises_ends_the_other_repeats_of_its_trial(tmp_path):
    long = scenario_for_task({"scenario": "ankle2d", "sequence": {"on_spot_s": 250.0, "forward_s": 0.0}})
    fields = {f.name: getattr(long, f.name) for f in dataclasses.fields(Scenario)}
    scenario = _OneRepeatRaises(**fields, marker=str(tmp_path / "raised"), parent=os.getpid())
    with SimTrialRunner(2) as runner:
        pool_pids = runner._get_pool().pids
        try:
            with pytest.raises(RuntimeError, match="this repeat raises"):
                runner.run(scenario, EXPERT, repeats=3, seed=0)
            # the other repeats walked 250 s each; the next trial must not queue behind them
            assert not any(pid_alive(p) for p in pool_pids), "the trial's other repeats walk on"
            result = runner.run("ankle2d", EXPERT, repeats=2, seed=1)  # a fresh pool serves the next trial
            assert result["repeats"] == 2 and not result["fell"]
        finally:
            runner._terminate()  # the pool this test started, whatever happened above
