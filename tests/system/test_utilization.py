from dataclasses import dataclass, field

import pytest

from simreal.cli.utilization import robot_idle_fraction, sim_idle_fraction_while_robot_busy


@dataclass
class R:
    fidelity: str
    attempts: list = field(default_factory=list)


def att(worker, start, end):
    return {"worker": worker, "started": start, "ended": end}


def test_sims_busy_the_whole_time_the_robot_walks_are_never_idle():
    records = [R("real", [att("robot", 0, 10)]), R("sim", [att("s1", 0, 5)]), R("sim", [att("s1", 5, 10)])]
    assert sim_idle_fraction_while_robot_busy(records) == pytest.approx(0.0)


def test_half_busy_and_fully_idle_workers_average():
    records = [R("real", [att("robot", 0, 10)]), R("sim", [att("s1", 0, 5)]), R("sim", [att("s2", 20, 30)])]
    # s1 idle 5 of 10, s2 idle 10 of 10
    assert sim_idle_fraction_while_robot_busy(records) == pytest.approx(0.75)


def test_no_robot_time_gives_none_and_robot_idle_is_measured_on_the_window():
    assert sim_idle_fraction_while_robot_busy([R("sim", [att("s1", 0, 5)])]) is None
    records = [R("real", [att("robot", 2, 4)]), R("real", [att("robot", 6, 8)])]
    assert robot_idle_fraction(records, 0, 10) == pytest.approx(0.6)


def test_overlapping_attempts_of_a_worker_are_counted_once():
    # a lost attempt whose end was recorded after the worker's next one began, on the robot and on a sim:
    # merged, the robot held a trial over [0, 10] and s1 over [0, 8]; counted twice, the fractions are wrong
    records = [R("real", [att("robot", 0, 6)]), R("real", [att("robot", 4, 10)]),
               R("sim", [att("s1", 0, 8)]), R("sim", [att("s1", 2, 5)])]
    assert sim_idle_fraction_while_robot_busy(records) == pytest.approx(0.2)
    overlapping = [R("real", [att("robot", 2, 5)]), R("real", [att("robot", 3, 6)])]
    assert robot_idle_fraction(overlapping, 0, 10) == pytest.approx(0.6)


def test_an_attempt_still_running_or_never_started_is_left_out():
    records = [R("real", [att("robot", 0, 10)]), R("real", [att("robot", 10, None)]),
               R("sim", [att("s1", 0, 5)]), R("sim", [att("s1", None, None)])]
    assert sim_idle_fraction_while_robot_busy(records) == pytest.approx(0.5)
    assert robot_idle_fraction(records, 0, 20) == pytest.approx(0.5)
