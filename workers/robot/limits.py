"""The robot PC's own limits on the gains a real trial may walk: the operator's, not the study's.

A study's bounds are set by whoever writes the study, on any machine, and the schema allows them wider
than the scenario's box (a lab may search wider in simulation). What reaches the robot is decided here:
each parameter must lie inside the study's bounds (the broker checks those too) *and* inside this
robot's limit, which is the scenario's box [0, x_max] unless the operator set it with
`simreal worker robot --limit NAME=LO:HI`. Anything outside is refused before the port is opened
(`real_trial.check_bounds` with these limits, as with the study's bounds).
"""
from __future__ import annotations

import math


def parse_limit(text: str) -> tuple[str, tuple[float, float]]:
    """`NAME=LO:HI` → (NAME, (LO, HI)); finite, LO ≤ HI, NAME a parameter of a known scenario."""
    from simreal.workers.gait.scenarios import SCENARIOS

    name, sep, span = text.partition("=")
    lo_text, sep2, hi_text = span.partition(":")
    try:
        lo, hi = float(lo_text), float(hi_text)
    except ValueError:
        lo = hi = math.nan
    if not (sep and sep2 and name) or not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ValueError(f"--limit {text!r}: expected NAME=LO:HI with finite LO ≤ HI, e.g. ankle_tilt.p=0:1.5")
    known = sorted({p for s in SCENARIOS.values() for p in s.names})
    if name not in known:
        raise ValueError(f"--limit {text!r}: no scenario has a parameter {name!r}; known: {', '.join(known)}")
    return name, (lo, hi)


def robot_limits(scenario, overrides: dict[str, tuple[float, float]]) -> dict[str, tuple[float, float]]:
    """This robot's limit for each of the scenario's parameters: the operator's, else the scenario's box."""
    return {name: overrides.get(name, box) for name, box in scenario.bounds.items()}


LIMIT = "this robot's limit"  # how a refusal names these limits (real_trial.check_bounds)


def describe(overrides: dict[str, tuple[float, float]]) -> str:
    if not overrides:
        return "limits: the scenario's box"
    return "limits: the scenario's box but " + ", ".join(f"{n} [{lo}, {hi}]" for n, (lo, hi) in overrides.items())
