"""The fake robot's physics in a process of its own, so that stepping PyBullet never delays a reply.

PyBullet holds the GIL while it steps (measured: a thread that sleeps 1 ms wakes ≈ 7 ms late while
another thread steps the plant), so the serial side cannot share a process with it and still answer in
well under a millisecond. `ProcessBackend` runs the backend in a spawned child and speaks to it over a
pipe: synchronously (`reset`, `step`, for start-up) or asynchronously (`submit`, then `result` once
`fileno()` is readable) from the server's select loop. The child exits when the pipe closes, so a
killed fake robot leaves no physics process behind.
"""
from __future__ import annotations

import multiprocessing as mp

from simreal.workers.robot.emulated import BodyState, run_request

PHYSICS_PRIORITY = 10


def _serve(conn, gap, seed: int, realtime: bool) -> None:
    from simreal.workers.robot.pybullet_backend import PyBulletBackend

    if realtime:
        from simreal.workers.robot.realtime import enter_realtime

        enter_realtime(PHYSICS_PRIORITY)  # below the serial side, which must preempt it at once
    backend = PyBulletBackend(gap, seed)
    try:
        while True:
            try:
                request = conn.recv()
            except (EOFError, OSError):
                break
            if request is None:
                break
            conn.send(run_request(backend, request))
    finally:
        backend.close()
        conn.close()


class ProcessBackend:
    def __init__(self, gap, seed: int = 0, realtime: bool = False) -> None:
        ctx = mp.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_serve, args=(child, gap, seed, realtime), daemon=True,
                                name="fake-robot-physics")
        self.proc.start()
        child.close()
        self.outstanding: tuple | None = None

    def submit(self, request: tuple) -> None:
        self.conn.send(request)
        self.outstanding = request

    def fileno(self) -> int:
        return self.conn.fileno()

    def ready(self) -> bool:
        """Whether the submitted request's answer has arrived."""
        return self.outstanding is not None and self.conn.poll()

    def result(self) -> tuple[tuple, BodyState]:
        request, self.outstanding = self.outstanding, None
        return request, self.conn.recv()

    def reset(self) -> BodyState:
        self.submit(("reset",))
        return self.result()[1]

    def step(self, targets, stiffness) -> BodyState:
        self.submit(("step", targets, stiffness))
        return self.result()[1]

    def close(self) -> None:
        try:
            self.conn.send(None)
        except (OSError, ValueError):
            pass
        self.proc.join(5)
        if self.proc.is_alive():
            self.proc.terminate()
            self.proc.join(5)
        self.conn.close()
