"""Start simreal processes on this machine (broker, function workers) and stop them by pid.

Used by `simreal bench broker`, `simreal run` and the tests. Every process is a fresh interpreter running
`simreal ARGS...`, never a fork: a Zenoh session does not survive fork (REFERENCE.md §9).

Each child runs in a session of its own, so a terminal's Ctrl-C (SIGINT to its foreground process group)
reaches only the parent, which stops its children by pid in the order it chooses (`simreal run`: the
robot worker first, the broker last). Out of the terminal's reach, a child must not outlive a parent that
is killed hard: each holds the read end of a *lifeline*, a pipe whose write end only the parent holds.
When the parent is gone — however it died — the child reads EOF, sends itself SIGTERM (its own orderly
stop: a robot worker stops its trial safely and reports it `interrupted`) and, if it has not exited
`kill_after` seconds later, SIGKILL. A child may also hold the lifelines of others (`outlives`): those see
EOF only when the parent and it are gone, so an orphaned `simreal run` still stops in its order. A child
started again after others were (`simreal run` restarts a dead broker) cannot be given to those others to
hold; it is told their pids instead (`after`) and, orphaned, waits for them to end, up to `grace` seconds.
"""
from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time
from typing import TYPE_CHECKING, Callable, Sequence, TextIO

if TYPE_CHECKING:  # not imported at run time: a child's boot (`_child_main`) needs no Zenoh
    from simreal.broker.client import Client


def free_port() -> int:
    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        return sock.getsockname()[1]


def endpoint(port: int) -> str:
    return f"tcp/127.0.0.1:{port}"


# The child's first code: watch the lifeline (argv: read fd, kill_after, held fds, pids to wait for, their
# grace), then `simreal ARGS`.
_BOOT = "from simreal.broker.processes import _child_main; _child_main()"


def spawn(args: Sequence[str], log_path: str | None = None, env: dict | None = None, *,
          outlives: Sequence[subprocess.Popen] = (), kill_after: float = 5.0,
          after: Sequence[subprocess.Popen] = (), grace: float = 0.0) -> subprocess.Popen:
    """`simreal ARGS...` as a child process in a session of its own, its stderr to `log_path` (or
    discarded), tied to this process by a lifeline (module docstring). It holds the lifelines of
    `outlives` (children of this module's `spawn`), which therefore stop only after it when this process dies.
    Orphaned, it waits up to `grace` seconds for the processes `after` to end, then gets SIGTERM, and SIGKILL
    `kill_after` seconds later."""
    held = [proc.lifeline.fd for proc in outlives if getattr(proc, "lifeline", None) is not None
            and proc.lifeline.fd >= 0]
    waits = [str(proc.pid) for proc in after if proc.poll() is None]
    err = open(log_path, "ab") if log_path else subprocess.DEVNULL
    read_end, write_end = os.pipe()  # both non-inheritable: no other child gets them
    try:
        proc = subprocess.Popen(
            [sys.executable, "-c", _BOOT, str(read_end), f"{kill_after:g}", ",".join(map(str, held)) or "-",
             ",".join(waits) or "-", f"{grace:g}", *args],
            stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL, stderr=err, env=env,
            start_new_session=True, pass_fds=(read_end, *held))
    except BaseException:
        os.close(write_end)
        raise
    finally:
        os.close(read_end)
        if log_path:
            err.close()
    proc.lifeline = _Lifeline(write_end)  # type: ignore[attr-defined]
    return proc


class _Lifeline:
    """The parent's write end of a child's lifeline, closed by `stop` and by nothing else: not when the Popen
    is collected (the cycle collector may collect a Popen whose child still runs, and closing it then would
    stop a child that should live). Without `stop` it stays open until this process ends."""

    def __init__(self, fd: int) -> None:
        self.fd = fd

    def close(self) -> None:
        if self.fd >= 0:
            os.close(self.fd)
            self.fd = -1


def _child_main() -> None:
    """In the child: start the lifeline's watcher, then run `simreal ARGS` as `python -m simreal.cli` would."""
    import threading

    read_end, kill_after, held, waits, grace = (int(sys.argv[1]), float(sys.argv[2]), sys.argv[3], sys.argv[4],
                                                float(sys.argv[5]))
    args = sys.argv[6:]
    for fd in [] if held == "-" else map(int, held.split(",")):
        os.set_inheritable(fd, False)  # held for this process alone, not for its own children
    os.set_inheritable(read_end, False)
    pids = [] if waits == "-" else [int(pid) for pid in waits.split(",")]
    threading.Thread(target=_watch_lifeline, args=(read_end, kill_after, pids, grace), name="lifeline",
                     daemon=True).start()
    from simreal.cli.main import main

    sys.argv = ["simreal", *args]
    sys.exit(main(args))


def _watch_lifeline(fd: int, kill_after: float, after: Sequence[int] = (), grace: float = 0.0) -> None:
    """Block until the parent (and whoever else holds this lifeline) is gone, and the processes `after` too
    (for `grace` seconds at most), then stop this process."""
    try:
        while os.read(fd, 4096):  # nobody writes: this returns b"" (EOF) when the last write end closes
            pass
    except OSError:
        pass
    deadline = time.monotonic() + grace
    while any(map(pid_alive, after)) and time.monotonic() < deadline:
        time.sleep(0.1)
    os.kill(os.getpid(), signal.SIGTERM)
    time.sleep(kill_after)
    os.kill(os.getpid(), signal.SIGKILL)


def pid_alive(pid: int) -> bool:
    """Whether process `pid` runs (a zombie, ended but not yet reaped, does not)."""
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True  # it exists, under another user
    try:
        with open(f"/proc/{pid}/stat") as stat:
            return stat.read().rsplit(")", 1)[1].split()[0] != "Z"  # the state follows the command's ")"
    except (OSError, IndexError):
        return False


def hold_pid_lock(path: str) -> tuple[TextIO | None, str]:
    """(the open file `path`, flock'd with this pid written in it, "") or, held by another process, (None, the pid
    it wrote). The lock holds until the file is closed and is released by the OS however this process ends: a
    stale lock file of a killed process is no lock."""
    import fcntl

    lock = open(path, "a+")
    try:
        fcntl.flock(lock, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except BlockingIOError:
        lock.seek(0)
        holder = lock.read().strip() or "?"
        lock.close()
        return None, holder
    lock.seek(0)
    lock.truncate()
    lock.write(f"{os.getpid()}\n")
    lock.flush()
    return lock, ""


def start_broker(port: int, ledger: str, *extra: str, log_path: str | None = None) -> subprocess.Popen:
    return spawn(["broker", "--listen", endpoint(port), "--ledger", ledger, *extra], log_path)


def start_function_worker(port: int, *extra: str, log_path: str | None = None) -> subprocess.Popen:
    return spawn(["worker", "function", "--connect", endpoint(port), *extra], log_path)


class Stopped(Exception):
    """A wait given up because the caller was asked to stop (Ctrl-C while `simreal run` starts up)."""


def wait_workers(client: Client, count: int, timeout: float = 20.0, fidelity: str | None = None,
                 stop: Callable[[], bool] | None = None) -> None:
    """Until `count` workers (of `fidelity`) are alive at the broker; `Stopped` as soon as `stop()` says so."""
    deadline = time.monotonic() + timeout
    while True:
        alive = [w for w in client.status()["workers"] if w["alive"] and fidelity in (None, w["fidelity"])]
        if len(alive) >= count:
            return
        if stop is not None and stop():
            raise Stopped("stopped while waiting for the workers")
        if time.monotonic() > deadline:
            raise TimeoutError(f"only {len(alive)} of {count} workers came up within {timeout} s")
        time.sleep(0.05)


def stop(procs: Sequence[subprocess.Popen], timeout: float = 5.0) -> None:
    """SIGCONT (in case it is frozen), SIGTERM, then SIGKILL what does not exit — only these pids; then
    cut their lifelines (nothing is left to stop)."""
    for proc in procs:
        if proc.poll() is None:
            try:
                os.kill(proc.pid, signal.SIGCONT)
                proc.terminate()
            except ProcessLookupError:
                pass
    deadline = time.monotonic() + timeout
    for proc in procs:
        try:
            proc.wait(max(0.1, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()
        lifeline = getattr(proc, "lifeline", None)
        if lifeline is not None:
            lifeline.close()
