"""The fake robot's physics clock, driven in simulated time as the server's loop drives it: the physics
keeps the wall clock whatever the host does, and the host's goals are stepped as they arrive."""
from __future__ import annotations

import math

import numpy as np
import pytest

from simreal.workers.robot.physics_clock import PhysicsClock

DT = 0.010
WAKE_S = 0.0003  # how late the simulated loop wakes from every sleep, as a real `select` does


def _drive(clock: PhysicsClock, commands: list[float], until: float,
           stalls: tuple[tuple[float, float], ...] = (), wake_s: float = WAKE_S) -> list[tuple[float, bool]]:
    """The server's loop in simulated time: goals arrive at `commands`; the loop sleeps until the next
    step or the next goals and wakes `wake_s` late (as a real `select` does), and during a stall (a, b) it
    does nothing until b. Returns (time, on goals) of every period stepped."""
    steps: list[tuple[float, bool]] = []
    pending = sorted(commands)
    i = 0
    while True:
        t = min(clock.next_step(), pending[i] if i < len(pending) else math.inf) + wake_s
        for a, b in stalls:
            if a <= t < b:
                t = b
        if t >= until:
            return steps
        while i < len(pending) and pending[i] <= t:  # goals read by the loop at t
            clock.command(t)
            i += 1
        if t >= clock.next_step():
            steps.append((t, clock.commanded))
            clock.step(t)


def _assert_keeps_the_wall_clock(clock: PhysicsClock, steps: list[tuple[float, bool]]) -> None:
    """At every step, the periods stepped are the wall clock's, within one period (and the late wake); the
    cases that call this skip none."""
    periods = 0
    for t, _ in steps:
        periods += 1
        wall = (t - clock.start) / DT
        assert abs(periods - wall) <= 1.0 + WAKE_S / DT + 1e-9, (t, periods, wall)


def _host(start: float, period: float, n: int, jitter: float, seed: int) -> list[float]:
    """A host on its absolute schedule: cycle k's goals arrive at start + k·period, late by up to `jitter`
    (a loaded machine)."""
    rng = np.random.default_rng(seed)
    return [start + k * period + rng.uniform(0, jitter) for k in range(n)]


def test_with_no_host_it_steps_every_period_on_its_own():
    clock = PhysicsClock(0.0, DT)
    steps = _drive(clock, [], until=1.0)
    assert len(steps) == 99 and not any(on_goals for _, on_goals in steps)
    assert np.allclose(np.diff([t for t, _ in steps]), DT)  # late wakes do not add up
    assert clock.skipped == 0


@pytest.mark.parametrize("phase", [0.0, 0.002, 0.0049, 0.0051, 0.008])
@pytest.mark.parametrize("period_ms", [10, 20])
def test_a_host_with_jitter_has_its_goals_stepped_as_they_arrive_and_moves_no_clock(phase, period_ms):
    """In any phase of the host against the robot's start, with up to 4 ms of jitter, for a host at the
    control rate and one at half of it: every cycle's goals are stepped within half a period of their
    arrival, and once the phase has locked (10 cycles) within the jitter (the host at the control rate:
    at once); and the robot keeps the wall clock. The earlier rule (step 1.5 periods after the last step
    on goals) fails here: with the 20 ms host its late wakes add up, 10 periods lost in 2.5 s."""
    period = period_ms / 1000
    clock = PhysicsClock(0.0, DT)
    commands = _host(0.3 + phase, period, int(1.5 / period), jitter=0.004, seed=period_ms)
    steps = _drive(clock, commands, until=2.5)
    on_goals = [t for t, on in steps if on]
    assert len(on_goals) == len(commands)
    delays = np.array(on_goals) - np.array(commands) - WAKE_S
    assert delays.min() >= -1e-9 and delays.max() <= DT / 2
    assert delays[10:].max() <= (1e-9 if period_ms == 10 else 0.004)
    _assert_keeps_the_wall_clock(clock, steps)
    assert clock.skipped == 0
    assert len(steps) == pytest.approx(250, abs=1)


def test_a_slow_host_does_not_slow_the_physics():
    """A host that writes every 11 ms (not on the control rate's schedule): the physics stays on the
    wall clock and steps on alone where the host falls a period behind; no goal waits more than half a
    period."""
    clock = PhysicsClock(0.0, DT)
    commands = [0.1 + 0.011 * k for k in range(150)]
    steps = _drive(clock, commands, until=1.8)
    on_goals = [t for t, on in steps if on]
    assert len(on_goals) == len(commands)
    assert all(0 <= t - c <= DT / 2 + WAKE_S for t, c in zip(on_goals, commands))
    _assert_keeps_the_wall_clock(clock, steps)
    assert sum(not on for t, on in steps if 0.2 < t < 1.7) >= 10  # the robot's own steps in between


def test_a_fast_host_cannot_run_the_physics_ahead_of_the_wall_clock():
    """Goals twice per period (a host that writes goals and then writes them again): one step per period."""
    clock = PhysicsClock(0.0, DT)
    commands = sorted([0.1 + DT * k for k in range(100)] + [0.1 + DT * k + 0.002 for k in range(100)])
    steps = _drive(clock, commands, until=1.2)
    _assert_keeps_the_wall_clock(clock, steps)
    assert all(b - a >= DT / 2 for (a, _), (b, _) in zip(steps, steps[1:]))


def test_a_stall_skips_the_periods_it_let_pass_and_counts_them():
    """The server's loop does nothing for 57 ms (with and without a host): the periods whose window passed
    are skipped, counted, and the clock goes on where the wall clock is."""
    for commands in ([], _host(0.05, DT, 100, jitter=0.002, seed=3)):
        clock = PhysicsClock(0.0, DT)
        steps = _drive(clock, commands, until=1.2, stalls=((0.5, 0.557),))
        assert 4 <= clock.skipped <= 6
        assert not any(0.5 <= t < 0.557 for t, _ in steps)
        periods = len(steps) + clock.skipped
        assert periods == pytest.approx(120, abs=1)
        assert clock.periods == periods
