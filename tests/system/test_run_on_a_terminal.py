"""`simreal run` on a terminal (a pseudo-terminal here): the live screen is redrawn whole every second, so a
line the run prints between two redraws — that it started a crashed sim worker again — must be part of the
screen, not wiped by the next redraw before anyone could read it."""
from __future__ import annotations

import os
import re
import signal
import subprocess
import sys
import threading
import time

import pytest

from simreal.broker.ledger import read_ledger
from simreal.broker.processes import free_port, pid_alive

pytestmark = pytest.mark.slow

CLEAR = "\x1b[H\x1b[J"  # what each redraw of the screen starts with


def test_a_restart_notice_stays_on_the_terminal_screen(tmp_path):
    out = tmp_path / "run"
    master, slave = os.openpty()
    run = subprocess.Popen([sys.executable, "-m", "simreal.cli", "run", "forrester", "--out", str(out), "--port",
                            str(free_port()), "-k", "1", "--no-report", "--function-delay", "0.3", "0.3",
                            "--set", "termination.min_iterations=14", "--set", "termination.max_iterations=14"],
                           stdout=slave, stderr=slave, stdin=subprocess.DEVNULL)
    os.close(slave)
    screen = bytearray()

    def read() -> None:  # drain the terminal, or the run blocks on a full one
        while True:
            try:
                data = os.read(master, 65536)
            except OSError:  # EIO: the run, the last writer, has exited
                return
            if not data:
                return
            screen.extend(data)

    reader = threading.Thread(target=read, daemon=True)
    reader.start()
    children: list[int] = []
    try:
        deadline = time.monotonic() + 120
        ledger = out / "ledger.sqlite"
        while not ledger.exists() or sum(t.state == "done" for t in read_ledger(str(ledger))[1]) < 3:
            assert run.poll() is None, screen.decode(errors="replace")[-3000:]
            assert time.monotonic() < deadline, "no trial finished"
            time.sleep(0.2)
        sim = int(re.search(r"started sim-1 \(pid (\d+)\)", (out / "run.log").read_text()).group(1))
        os.kill(sim, signal.SIGKILL)  # a crash of the run's sim worker (started by this test through the run)
        run.wait(timeout=180)
        reader.join(timeout=10)
        children = [int(p) for p in re.findall(r"\(pid (\d+)\)", (out / "run.log").read_text())]
    finally:
        if run.poll() is None:
            run.send_signal(signal.SIGINT)
            try:
                run.wait(60)
            except subprocess.TimeoutExpired:
                run.kill()
                run.wait()
        os.close(master)
        for pid in children:  # leftovers of a failing run, by pid
            if pid_alive(pid):
                os.kill(pid, signal.SIGKILL)
    text = screen.decode(errors="replace")
    assert run.returncode == 0, text[-3000:]
    last_screen = text.rsplit(CLEAR, 1)[-1]
    assert "STOPPED" in last_screen, last_screen  # the final snapshot's screen
    assert re.search(r"sim-1 \(sim\) pid %d exited with -9; started it again" % sim, last_screen), last_screen
