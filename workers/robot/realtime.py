"""Real-time scheduling for the 100 Hz loops (the worker's cycle and the fake robot's physics).

Measured on this 2-core machine under a load average of ≈ 5: a plain `sleep`-paced 10 ms loop has a p99
jitter of ≈ 3 ms, the same loop under SCHED_FIFO ≈ 0.08 ms. The robot PC's own software runs its loop at
real-time priority for the same reason. Only the calling thread is changed (Linux applies the policy
per thread), so Zenoh's threads, created earlier, keep the normal policy. Without the privilege
(CAP_SYS_NICE), or with SIMREAL_NO_REALTIME=1 in the environment, this is a no-op that says so.
"""
from __future__ import annotations

import contextlib
import os

DEFAULT_PRIORITY = 20  # of 1..99: below the kernel's threaded IRQs (50), above every normal process
BACKGROUND_PRIORITY = 5  # the rest of the robot worker's threads: above normal processes, below the loop


def enter_realtime(priority: int = DEFAULT_PRIORITY) -> tuple[bool, str]:
    """Switch the calling thread to SCHED_FIFO at `priority`; (ok, message)."""
    if os.environ.get("SIMREAL_NO_REALTIME", "") not in ("", "0"):
        return False, "real-time scheduling off (SIMREAL_NO_REALTIME)"
    if not hasattr(os, "sched_setscheduler"):
        return False, "real-time scheduling not available on this platform"
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
        return True, f"SCHED_FIFO priority {priority}"
    except (PermissionError, OSError) as exc:
        return False, f"no real-time scheduling ({exc}); timing will follow the system's load"


def leave_realtime(policy: int | None = None, priority: int = 0) -> None:
    """Back to `policy` at `priority` (default: normal scheduling)."""
    if hasattr(os, "sched_setscheduler"):
        try:
            os.sched_setscheduler(0, os.SCHED_OTHER if policy is None else policy, os.sched_param(priority))
        except OSError:
            pass


@contextlib.contextmanager
def realtime(enabled: bool = True, priority: int = DEFAULT_PRIORITY):
    """Run the block at real-time priority (if enabled and permitted), then return to the thread's own
    policy: in `simreal worker robot` that is SCHED_FIFO at BACKGROUND_PRIORITY, not normal scheduling."""
    ok = False
    before: tuple[int | None, int] = (None, 0)
    if enabled and hasattr(os, "sched_getscheduler"):
        before = os.sched_getscheduler(0), os.sched_getparam(0).sched_priority
    if enabled:
        ok, _ = enter_realtime(priority)
    try:
        yield ok
    finally:
        if ok:
            leave_realtime(*before)
