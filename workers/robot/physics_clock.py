"""When the fake robot steps its physics: on the host's goals, on a grid that keeps the wall clock.

A real servo takes a goal when it arrives and the real world never falls behind the wall clock. The
emulation steps in periods of Δt = 10 ms, so it must choose when each period is taken:

- Period p is due at  t_p = t_0 + (p + 1)·Δt + θ,  a grid on the wall clock with a phase θ.
- Goals from the host step the due period at once, if they come within half a period of t_p (and at
  least half a period after the last step, so that one command never takes two periods at once). This
  gives the real-time robot the direct path's latency in every phase: a goal written in cycle k is seen
  moving at the read of cycle k + 1 (`tests/robot/test_fake_robot_latency.py`).
- With no goals (no host, a late cycle, a host slower than Δt) the robot steps on alone at t_p + Δt/2:
  the host has half a period of grace.
- θ follows the host's phase: each step on goals that arrived e seconds after t_p moves θ by γ·e (γ = 1/4),
  so the host's commands come in the middle of their window, far from the edges where jitter would
  make them miss it. |θ| ≤ Δt/2: the grid never leaves the wall clock by more than half a period.
- A stall of the server (this machine is loaded) that lets a period's window pass skips the period and
  counts it: steps + skipped periods = the wall clock's periods, whatever the host does.

Why a grid, not the server's earlier rule (step 1.5 periods after the last step on goals, and goals no
sooner than half a period after any step): timed from the last step, every late wake of the loop and
every late command moved the robot's clock for good. With a host writing every 20 ms the physics fell
up to 5 periods behind the wall clock in 2.5 s here, none of them counted as skipped (a CI run failed on
it), and 10 in the simulated loop of `tests/robot/test_physics_clock.py` with wakes 0.3 ms late.
"""
from __future__ import annotations

import math

from simreal.workers.gait.plant import CONTROL_DT


class PhysicsClock:
    """The fake robot's schedule of physics periods, as the module docstring states it; its server calls
    `command` when goals arrive, and `step` when `next_step()` has come."""

    def __init__(self, start: float, dt: float = CONTROL_DT, phase_gain: float = 0.25) -> None:
        self.start = start
        self.dt = dt
        self.phase_gain = phase_gain  # γ
        self.phase = 0.0  # θ, in [-Δt/2, Δt/2]
        self.periods = 0  # periods stepped or skipped since `start`
        self.skipped = 0
        self.commanded_at: float | None = None  # when goals came, if they have since the last step
        self.last_step = -math.inf

    @property
    def due(self) -> float:
        """t_p: when the next period is due on the wall clock."""
        return self.start + (self.periods + 1) * self.dt + self.phase

    @property
    def commanded(self) -> bool:
        return self.commanded_at is not None

    def command(self, now: float) -> None:
        """The host has written its goals (at `now`): the next period steps on them."""
        if self.commanded_at is None:
            self.commanded_at = now

    def next_step(self) -> float:
        """When the next period is to be stepped, as things stand."""
        if self.commanded:
            return max(self.due - self.dt / 2, self.last_step + self.dt / 2)
        return self.due + self.dt / 2

    def step(self, now: float) -> int:
        """Take the period due at `now` (call when `now >= next_step()`); returns the periods whose window
        passed before it (a stall), which are skipped, not stepped."""
        skipped = max(0, math.floor((now - self.due - self.dt / 2) / self.dt))
        self.periods += skipped
        self.skipped += skipped
        if self.commanded_at is not None:  # lock the grid's phase on the host's
            error = min(max(self.commanded_at - self.due, -self.dt / 2), self.dt / 2)
            self.phase = min(max(self.phase + self.phase_gain * error, -self.dt / 2), self.dt / 2)
        self.periods += 1
        self.last_step = now
        self.commanded_at = None
        return skipped
