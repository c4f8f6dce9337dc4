"""The report's and the experiments' pool of walk processes."""
from __future__ import annotations

import multiprocessing as mp
import multiprocessing.pool
import signal


def spawn_pool(processes: int) -> multiprocessing.pool.Pool:
    """Spawn processes (PyBullet's state is per process) that leave Ctrl-C to the parent.

    Ctrl-C reaches the terminal's whole process group: each walk process printed its own KeyboardInterrupt
    traceback while the parent ended the command with exit code 130. The parent alone stops, and it
    terminates the pool on the way out (the callers' `with` or `finally`)."""
    return mp.get_context("spawn").Pool(processes, initializer=_leave_interrupts_to_the_parent)


def _leave_interrupts_to_the_parent() -> None:
    signal.signal(signal.SIGINT, signal.SIG_IGN)
