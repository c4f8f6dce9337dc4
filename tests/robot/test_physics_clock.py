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
    """At every step, the periods taken (stepped or skipped) are the wall clock's, within 1.5 periods (and
    the late wake): the grid's phase θ is within a period of the start's, and a period is taken up to half
    a period after it is due."""
    periods = 0
    for t, _ in steps:
        periods += 1
        wall = (t - clock.start) / DT
        assert abs(periods - wall) <= 1.5 + WAKE_S / DT + 1e-9, (t, periods, wall)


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
    _assert_keeps_the_wall_clock(clock, steps)
    on_goals = [t for t, on in steps if on]
    assert len(on_goals) == len(commands)
    delays = np.array(on_goals) - np.array(commands) - WAKE_S
    assert delays.min() >= -1e-9 and delays.max() <= DT / 2
    assert delays[10:].max() <= (1e-9 if period_ms == 10 else 0.004)
    assert clock.skipped == 0
    assert len(steps) == pytest.approx(250, abs=2)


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
    """Goals twice per period (a host that writes goals and then writes them again): one step per period,
    on the first write of each."""
    clock = PhysicsClock(0.0, DT)
    first = [0.1 + DT * k for k in range(100)]
    steps = _drive(clock, sorted(first + [t + 0.002 for t in first]), until=1.2)
    _assert_keeps_the_wall_clock(clock, steps)
    assert all(b - a >= DT / 2 for (a, _), (b, _) in zip(steps, steps[1:]))
    assert np.allclose([t for t, on in steps if on], np.array(first) + WAKE_S)


def test_a_stall_skips_the_periods_it_let_pass_and_counts_them():
    """The server's loop does nothing for 57 ms (with and without a host): the periods whose window passed
    are skipped, counted, and the clock goes on where the wall clock is."""
    for commands in ([], _host(0.05, DT, 100, jitter=0.002, seed=3)):
        clock = PhysicsClock(0.0, DT)
        steps = _drive(clock, commands, until=1.2, stalls=((0.5, 0.557),))
        assert 4 <= clock.skipped <= 6
        assert not any(0.5 <= t < 0.557 for t, _ in steps)
        periods = len(steps) + clock.skipped
        assert periods == pytest.approx(120, abs=2)
        assert clock.periods == periods


def test_a_late_cycle_costs_its_own_goals_a_period_and_no_more():
    """A host at the control rate whose every 20th cycle comes 7 ms late (past the half period of grace):
    the robot steps that period alone, steps the late goals at the next, and takes the host's next goals
    as the same cycle's (a period has been stepped for it). So the robot is not left a period ahead of
    the host: every other cycle's goals are stepped the moment they arrive, and no period is lost."""
    clock = PhysicsClock(0.0, DT)
    commands = [0.1 + DT * k + (0.007 if k % 20 == 10 else 0.0) for k in range(150)]
    steps = _drive(clock, commands, until=1.7)
    _assert_keeps_the_wall_clock(clock, steps)
    late = {k for k in range(150) if k % 20 in (10, 11)}  # the late cycle and its successor
    on_goals = [t for t, on in steps if on]
    assert len(on_goals) == len(commands) - len(late) // 2  # the successors step no period of their own
    stepped = iter(on_goals)
    for k, c in enumerate(commands):
        if k % 20 == 11:
            continue
        t = next(stepped)
        if k not in late:
            assert t - c == pytest.approx(WAKE_S), (k, t, c)
    assert sum(not on for t, on in steps if 0.11 < t < 1.59) == len(late) // 2  # the robot alone: once per late cycle
    assert clock.skipped == 0 and len(steps) == pytest.approx(170, abs=2)
