"""J spawn-started processes that walk one repeat at a time each, every process over a pipe of its own.

Not `multiprocessing.Pool`: its processes share one task queue, whose read lock an idle process holds
while it waits for a task. A process killed while idle (the OOM killer, an operator's `kill -9`) leaves
that lock taken, and the pool never hands out a task again. It also replaces a dead process without a
word and drops the task that process held. Here a death costs at most the repeat its process held, and
the process's sentinel shows it at once.
"""
from __future__ import annotations

import multiprocessing as mp
import multiprocessing.connection
import os
import signal
import threading
import time
from dataclasses import dataclass
from typing import Any, Callable, Sequence


class PoolProcessDied(RuntimeError):
    """A process died while it walked a repeat; that repeat's result will never come."""


def _exit_text(code: int) -> str:
    """A process's exit code in words (negative: the signal that ended it)."""
    if code >= 0:
        return f"exit code {code}"
    try:
        name = signal.Signals(-code).name
    except ValueError:
        name = f"signal {-code}"
    return f"{name}, e.g. the OOM killer" if -code == signal.SIGKILL else name


def _exit_with_parent(parent_pid: int, poll_s: float = 0.5) -> None:
    """A thread that ends this process once its parent is gone (a SIGKILLed worker's pool would otherwise
    walk on as orphans until their walk ends). Ctrl-C in a terminal reaches the whole process group: it is
    the parent's to handle (it cancels the trial and ends the pool), not a death of this process that would
    cost the trial an attempt."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)

    def watch() -> None:
        while os.getppid() == parent_pid:
            time.sleep(poll_s)
        os._exit(1)

    threading.Thread(target=watch, name="parent-watch", daemon=True).start()


def _serve(conn: mp.connection.Connection, parent_pid: int) -> None:
    """A pool process: (fn, args) in, (True, value) or (False, exception) out, until None or EOF."""
    _exit_with_parent(parent_pid)
    while True:
        try:
            task = conn.recv()
        except EOFError:
            return
        if task is None:
            return
        fn, args = task
        try:
            reply: tuple[bool, Any] = (True, fn(*args))
        except BaseException as exc:  # noqa: BLE001 - the repeat's failure is the caller's to raise
            reply = (False, exc)
        try:
            conn.send(reply)
        except Exception as exc:  # noqa: BLE001 - an unpicklable result or exception: say what it was
            conn.send((False, RuntimeError(f"a repeat's outcome could not be sent back: {type(exc).__name__}: "
                                           f"{exc}; the outcome was {reply[1]!r:.500}")))


@dataclass
class _Slot:
    process: Any  # a spawn-context Process
    conn: mp.connection.Connection


class WalkerPool:
    """`jobs` processes kept across trials; `map` spreads one trial's repeats over them."""

    def __init__(self, jobs: int) -> None:
        # spawn: PyBullet and Zenoh state must not be inherited through fork (REFERENCE.md §9)
        self._ctx = mp.get_context("spawn")
        self._slots = [self._start() for _ in range(jobs)]
        self.closed = False

    def _start(self) -> _Slot:
        ours, theirs = self._ctx.Pipe(duplex=True)
        process = self._ctx.Process(target=_serve, args=(theirs, os.getpid()), daemon=True, name="simreal-walker")
        process.start()
        theirs.close()
        return _Slot(process, ours)

    @property
    def pids(self) -> list[int]:
        return [slot.process.pid for slot in self._slots]

    def map(self, fn: Callable, args: Sequence[tuple], on_result: Callable[[int, Any], None],
            should_stop: Callable[[], bool], timeout: float) -> None:
        """fn(*args[k]) for every k, on_result(k, value) as each one ends (in any order).

        Raises the first repeat's exception, RuntimeError("cancelled") once `should_stop()`,
        PoolProcessDied, or TimeoutError when no repeat ended for `timeout` s. If repeats were still running
        then, the pool is terminated (`closed`): nobody wants them, and the next trial would queue behind."""
        todo = list(enumerate(args))
        busy: dict[int, int] = {}  # slot index -> repeat index
        last = time.monotonic()
        try:
            while todo or busy:
                for i, slot in enumerate(self._slots):
                    if i in busy or not todo:
                        continue
                    if slot.process.exitcode is not None:  # died idle: it held nothing, so nothing is lost
                        slot.conn.close()
                        self._slots[i] = slot = self._start()
                    k, a = todo.pop(0)
                    busy[i] = k
                    try:
                        slot.conn.send((fn, a))
                    except OSError:  # died since the check above, and took the repeat with it
                        self._died(slot)
                if should_stop():
                    raise RuntimeError("cancelled")
                watched = [self._slots[i].conn for i in busy] + [self._slots[i].process.sentinel for i in busy]
                mp.connection.wait(watched, timeout=0.05)
                for i in list(busy):
                    slot = self._slots[i]
                    if slot.conn.poll():
                        try:
                            ok, value = slot.conn.recv()
                        except (EOFError, OSError):
                            self._died(slot)
                        k = busy.pop(i)
                        if not ok:
                            raise value
                        on_result(k, value)
                        last = time.monotonic()
                    elif slot.process.exitcode is not None:
                        self._died(slot)
                if busy and time.monotonic() - last > timeout:
                    raise TimeoutError(f"no repeat finished within {timeout:.0f} s (a simulation process hung); "
                                       "the pool was restarted")
        except BaseException:
            if busy:
                self.terminate()
            raise

    def _died(self, slot: _Slot) -> None:
        slot.process.join(1.0)
        code = slot.process.exitcode
        how = _exit_text(code) if code is not None else "its pipe closed"
        raise PoolProcessDied(f"a simulation process died mid-trial ({how}), its repeat is lost; "
                              "the pool was restarted")

    def terminate(self) -> None:
        """End every process now, mid-walk or not."""
        for slot in self._slots:
            if slot.process.is_alive():
                slot.process.terminate()
        self._reap(2.0)

    def close(self) -> None:
        """Let idle processes leave; end any that does not within 5 s."""
        for slot in self._slots:
            try:
                slot.conn.send(None)
            except OSError:
                pass
        self._reap(5.0)

    def _reap(self, grace: float) -> None:
        deadline = time.monotonic() + grace
        for slot in self._slots:
            slot.process.join(max(0.0, deadline - time.monotonic()))
            if slot.process.is_alive():
                slot.process.kill()
                slot.process.join()
            slot.conn.close()
        self.closed = True
