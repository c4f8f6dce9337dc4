"""The fake robot's serial side: a pseudo-terminal that speaks for the emulated CM730 and servos.

`os.openpty()` gives a master/slave pair; the slave is put in raw mode (no echo, no line discipline, no
XON/XOFF: every byte value passes) and PATH becomes a symlink to it, so the robot worker opens PATH as it
would open /dev/ttyUSB0. One thread does everything, in real time: it answers the host's packets as they
arrive, as late as the real bus would (the bytes' time at 1 Mbps plus each device's return delay: a
cycle's bulk read takes ≈ 2.6 ms on the wire), and starts a 10 ms physics step of the emulated robot
whenever the host has written its goals for the cycle. With the PyBullet body the step runs in a child
process (`physics_process`) and its result is written into the control tables when it arrives, so
replies never wait for the physics.

Why the step follows the host's command and not a clock of its own: a real servo takes a goal when it
arrives. An emulation that steps on its own 10 ms clock takes it 0–10 ms later, at its next tick, and
in the phases where that tick falls between the host's read and its write (measured: the 3 ms of the
bulk read's round trip, ≈ 30–45 % of walks) the robot answers a whole cycle later — 4 cycles of latency
instead of the gap's 3, a robot that falls more often than the direct evaluation (`direct.py`), which
ticks in step with the controller, says it does. Stepping on the command gives the real-time robot the
direct path's timing in every phase, so the experiments' ground truth is the robot `simreal run` walks.
The physics still keeps the wall clock: the periods lie on a 10 ms grid whose phase follows the host's,
and when the host's goals do not come (no host, a late cycle, a slower host) the server steps on alone,
half a period after the period was due (`physics_clock.py`).

Killing the process closes the master: the worker's next read fails (EOF on the slave), which is how a
USB cable pulled out of the robot looks too.

PATH is this fake robot's while it holds PATH.lock (flock, its pid inside; `claim_link`): a second one on
the same PATH is refused, and only a stale link of a fake robot is replaced, never a file or a device node.
On exit the link is removed only if it still points to this fake robot's pty.
"""
from __future__ import annotations

import errno
import os
import select
import threading
import time
import tty
from dataclasses import dataclass, field
from typing import TextIO

from simreal.broker.processes import hold_pid_lock
from simreal.workers.robot.emulated import EmulatedRobot
from simreal.workers.robot.physics_clock import PhysicsClock


@dataclass
class ServerStats:
    ticks: int = 0  # physics periods stepped
    overruns: int = 0  # physics periods skipped: the loop stalled, or the physics was not done
    requests: int = 0
    bytes_in: int = 0
    bytes_out: int = 0
    tick_seconds: list[float] = field(default_factory=list)


class LinkRefused(RuntimeError):
    """`--link PATH` cannot be this fake robot's: what is at PATH is not ours to replace."""


def claim_link(link: str) -> TextIO:
    """The open lock file `link`.lock (flock'd, released by the OS when this process dies), or LinkRefused.
    PATH is replaced only if nothing is there or it is a stale link of a fake robot: a second fake robot on one
    PATH took the link over from the first, still running, and removed it on exit; a regular file or a device
    node (`--link /dev/ttyUSB0` as root) was replaced."""
    folder = os.path.dirname(os.path.abspath(link))
    if not os.path.isdir(folder):
        what = "is not a folder" if os.path.exists(folder) else f"does not exist ({os.strerror(errno.ENOENT)})"
        raise LinkRefused(f"--link {link}: the folder {folder} {what}")
    _check_replaceable(link)
    try:
        lock, holder = hold_pid_lock(os.path.join(os.path.realpath(folder), os.path.basename(link)) + ".lock")
    except OSError as exc:
        raise LinkRefused(f"--link {link}: cannot create its lock file: {exc.strerror}") from None
    if lock is None:
        raise LinkRefused(f"--link {link} is in use by another fake robot (pid {holder}); stop it first, "
                          "or choose another --link")
    return lock


def _check_replaceable(link: str) -> None:
    """LinkRefused unless PATH is free, or a symlink left by a fake robot: dangling or to a pty (a dead fake
    robot's pty, gone or given to a terminal since). A symlink to anything else (udev's /dev/serial/by-id/...
    to a real adapter) is not ours either."""
    if not os.path.lexists(link):
        return
    if not os.path.islink(link):
        raise LinkRefused(f"--link {link} exists and is not a symlink: not replaced (choose another --link)")
    target = os.path.join(os.path.dirname(link), os.readlink(link))
    if os.path.exists(target) and not os.path.realpath(target).startswith("/dev/pts/"):
        raise LinkRefused(f"--link {link} is a symlink to {os.readlink(link)}, not a fake robot's pty: "
                          "not replaced (choose another --link)")


def make_link(link: str, target: str) -> None:
    """Point `link` at `target`, replacing a stale link atomically (the caller holds claim_link's lock)."""
    _check_replaceable(link)
    tmp = f"{link}.tmp{os.getpid()}"
    if os.path.lexists(tmp):
        os.unlink(tmp)
    os.symlink(target, tmp)
    os.replace(tmp, link)


class FakeRobotServer:
    def __init__(self, robot: EmulatedRobot, link: str, wire_baud: int = 1_000_000) -> None:
        self.robot = robot
        self.wire_baud = wire_baud  # answer as late as the bytes take on the real bus (0: at once)
        self.link = link
        self.stats = ServerStats()
        self.stop = threading.Event()
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.slave_name = os.ttyname(self.slave)
        make_link(link, self.slave_name)

    def _answer(self, data: bytes) -> None:
        """Answer what arrived. The replies go out together after the time the request and the replies
        take on the real bus (10 bits per byte at `wire_baud`) plus the devices' return delays: the
        host sees the real bus's round trip, at the price of one sleep per request."""
        self.stats.bytes_in += len(data)
        replies = self.robot.bus.handle(data)
        self.stats.requests = self.robot.bus.requests
        if not replies:
            return
        wait = sum(delay for delay, _ in replies)
        if self.wire_baud:
            wait += (len(data) + sum(len(r) for _, r in replies)) * 10 / self.wire_baud
        if wait > 0:
            _sleep_precise(wait)
        out = b"".join(r for _, r in replies)
        self._write_all(out)
        self.stats.bytes_out += len(out)

    def _write_all(self, data: bytes) -> None:
        view = memoryview(data)
        while view:
            try:
                n = os.write(self.master, view)
                view = view[n:]
            except BlockingIOError:
                select.select([], [self.master], [], 0.01)

    def serve(self, duration: float | None = None) -> ServerStats:
        """Run until `stop` is set (or `duration` s pass)."""
        robot = self.robot
        remote = hasattr(robot.backend, "submit")  # physics in another process: do not wait for it
        start = time.monotonic()
        clock = PhysicsClock(start)
        goal_writes = robot.bus.goal_writes
        while not self.stop.is_set():
            now = time.monotonic()
            if duration is not None and now - start >= duration:
                break
            if now >= clock.next_step():
                self.stats.overruns += clock.step(now)  # periods a stall of this loop let pass
                self._step(remote)
                continue
            fds = [self.master] + ([robot.backend.fileno()] if remote and robot.backend.outstanding else [])
            readable, _, _ = select.select(fds, [], [], max(0.0, clock.next_step() - now))
            if remote and robot.backend.outstanding and robot.backend.fileno() in readable:
                robot.complete(*robot.backend.result())
            if self.master in readable:
                try:
                    data = os.read(self.master, 4096)
                    arrived = time.monotonic()
                except (BlockingIOError, InterruptedError):
                    continue
                except OSError:  # EIO: nobody has the slave open; keep serving
                    time.sleep(0.001)
                    continue
                if data:
                    self._answer(data)
                if robot.bus.goal_writes != goal_writes:  # the host's goals for this cycle: step on them
                    goal_writes = robot.bus.goal_writes
                    clock.command(arrived)
        return self.stats

    def _step(self, remote: bool) -> None:
        """One physics period: stepped here, or submitted to the physics process (skipped, and counted,
        if that has not finished the last one)."""
        t0 = time.monotonic()
        robot = self.robot
        if not remote:
            robot.tick()
        elif robot.backend.outstanding is not None and not robot.backend.ready():
            self.stats.overruns += 1
            return
        else:
            if robot.backend.outstanding is not None:  # finished, not yet collected by the select loop
                robot.complete(*robot.backend.result())
            request = robot.next_request()
            if request is not None:
                robot.backend.submit(request)
        self.stats.ticks += 1
        self.stats.tick_seconds.append(time.monotonic() - t0)
        if len(self.stats.tick_seconds) > 1000:
            del self.stats.tick_seconds[:500]

    def close(self) -> None:
        try:
            if os.path.islink(self.link) and os.readlink(self.link) == self.slave_name:
                os.unlink(self.link)
        except OSError:
            pass
        for fd in (self.master, self.slave):
            try:
                os.close(fd)
            except OSError:
                pass
        self.robot.close()


def _sleep_precise(seconds: float) -> None:
    """Sleep for short delays (tens of µs to ms) without the scheduler's coarse rounding: sleep all but
    the last 0.3 ms, spin the rest."""
    end = time.perf_counter() + seconds
    if seconds > 0.0005:
        time.sleep(seconds - 0.0003)
    while time.perf_counter() < end:
        pass
