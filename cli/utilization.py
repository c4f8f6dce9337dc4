"""How busy the workers of a study were, from the attempts in the ledger.

The number the scheduling design is about: while the robot walks, the simulation workers should not sit
idle. `sim_idle_fraction_while_robot_busy` is 1 − (time a sim worker held a trial while the robot held
one) / (time the robot held one), averaged over sim workers.
"""
from __future__ import annotations

from typing import Any, Iterable


def _merge(intervals: Iterable[tuple[float, float]]) -> list[tuple[float, float]]:
    out: list[tuple[float, float]] = []
    for start, end in sorted(intervals):
        if out and start <= out[-1][1]:
            out[-1] = (out[-1][0], max(out[-1][1], end))
        else:
            out.append((start, end))
    return out


def _overlap(a: list[tuple[float, float]], b: list[tuple[float, float]]) -> float:
    total, i, j = 0.0, 0, 0
    while i < len(a) and j < len(b):
        lo, hi = max(a[i][0], b[j][0]), min(a[i][1], b[j][1])
        total += max(0.0, hi - lo)
        if a[i][1] < b[j][1]:
            i += 1
        else:
            j += 1
    return total


def busy_intervals(records: Iterable[Any]) -> dict[tuple[str, str], list[tuple[float, float]]]:
    """(fidelity, worker) → merged intervals during which that worker held an attempt."""
    spans: dict[tuple[str, str], list[tuple[float, float]]] = {}
    for record in records:
        for attempt in record.attempts:
            if attempt.get("started") is None or attempt.get("ended") is None:
                continue
            spans.setdefault((record.fidelity, attempt["worker"]), []).append(
                (float(attempt["started"]), float(attempt["ended"])))
    return {key: _merge(v) for key, v in spans.items()}


def sim_idle_fraction_while_robot_busy(records: Iterable[Any]) -> float | None:
    """Mean over sim workers of the fraction of the robot's busy time in which they held no trial."""
    spans = busy_intervals(records)
    robot = _merge(iv for (fid, _), ivs in spans.items() if fid == "real" for iv in ivs)
    robot_time = sum(end - start for start, end in robot)
    sims = [ivs for (fid, _), ivs in spans.items() if fid == "sim"]
    if robot_time <= 0 or not sims:
        return None
    return sum(1.0 - _overlap(ivs, robot) / robot_time for ivs in sims) / len(sims)


def robot_idle_fraction(records: Iterable[Any], start: float, end: float) -> float | None:
    """Fraction of [start, end] in which the robot held no trial."""
    spans = busy_intervals(records)
    robot = _merge(iv for (fid, _), ivs in spans.items() if fid == "real" for iv in ivs)
    if end <= start:
        return None
    return 1.0 - _overlap(robot, [(start, end)]) / (end - start)
