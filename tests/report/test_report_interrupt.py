"""Ctrl-C during `simreal report`'s evaluation walks: exit code 130 and one quiet stop, no traceback from
each walk process (the terminal sends SIGINT to the whole process group), no half-written evaluation, and
no walk process left behind."""
from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

SHIPPED = Path(__file__).parents[2] / "report" / "results" / "run_ankle2d"


def _children(pid: int) -> list[int]:
    """The processes whose parent is `pid` (from /proc: Linux)."""
    out = []
    for entry in os.listdir("/proc"):
        if not entry.isdigit():
            continue
        try:
            stat = Path(f"/proc/{entry}/stat").read_text()
        except OSError:
            continue
        if int(stat.rsplit(")", 1)[1].split()[1]) == pid:
            out.append(int(entry))
    return out


def test_ctrl_c_during_the_evaluation_walks_stops_quietly(tmp_path):
    run = tmp_path / "run"
    run.mkdir()
    for name in ("ledger.sqlite", "study.toml", "result.json"):
        shutil.copy(SHIPPED / name, run / name)
    proc = subprocess.Popen([sys.executable, "-m", "simreal.cli", "report", str(run), "--walks", "20", "--jobs", "2"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        deadline = time.monotonic() + 120
        while len(walkers := _children(proc.pid)) < 2 and time.monotonic() < deadline and proc.poll() is None:
            time.sleep(0.1)
        assert len(walkers) >= 2, "the evaluation's walk processes did not start"
        time.sleep(3.0)  # into their walks (40 of ≈ 1 s each: far from done)
        os.killpg(proc.pid, signal.SIGINT)  # what Ctrl-C in a terminal does
        out, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
            proc.wait()
    assert proc.returncode == 130, err
    # nothing: "Process SpawnPoolWorker-1:" and a traceback from each walk process before (and pybullet's banner)
    assert err.strip() == "", err
    assert not (run / "evaluation.json").exists() and not (run / "evaluation_traces.npz").exists()
    deadline = time.monotonic() + 10
    while (alive := [p for p in walkers if _running(p)]) and time.monotonic() < deadline:
        time.sleep(0.1)
    assert not alive, f"walk processes left running: {[_cmdline(p) for p in alive]}"


def _running(pid: int) -> bool:
    try:
        return Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0] != "Z"
    except OSError:
        return False


def _cmdline(pid: int) -> str:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().replace(b"\0", b" ").decode()
    except OSError:
        return f"{pid} (gone)"


def test_a_walk_process_leaves_ctrl_c_to_its_parent():
    """The mechanism, without the race above (whether a walk process prints before the parent's terminate()
    ends it depends on timing): SIGINT to a pool process leaves it alive and working."""
    from simreal.report.walk_pool import spawn_pool

    with spawn_pool(1) as pool:
        pid = pool.apply_async(os.getpid).get(timeout=60)
        os.kill(pid, signal.SIGINT)
        time.sleep(0.5)
        assert pool.apply_async(os.getpid).get(timeout=30) == pid  # not replaced: it never died
