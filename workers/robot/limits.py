"""The robot PC's own limits on the gains a real trial may walk: the operator's, not the study's.

A study's bounds are set by whoever writes the study, on any machine, and the schema allows them wider
than the scenario's box (a lab may search wider in simulation). What reaches the robot is decided here:
each parameter must lie inside the study's bounds (the broker checks those too) *and* inside this
robot's limit, which is the scenario's box [0, x_max] unless the operator set it with
`simreal worker robot --limit NAME=LO:HI`. Anything outside is refused before the port is opened
(`real_trial.check_bounds` with these limits, as with the study's bounds).

The study's task sets the walk too (a `[task.sequence]` may ask up to 300 s per phase at up to 0.6 m/s, the
gait's top speed): the robot PC bounds that as well (`WalkLimits`, the worker's
`--max-walk-s` and `--max-distance-m`), by the floor space and the time the lab has, before the port is opened.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

MAX_WALK_S = 30.0  # the paper's walk takes 10 s (3 on the spot, 7 forward)
MAX_DISTANCE_M = 3.0  # the paper's walk goes 2.1 m forward (0.3 m/s for 7 s)


@dataclass(frozen=True)
class WalkLimits:
    """How long and how far this robot may walk in one real trial."""

    max_walk_s: float = MAX_WALK_S
    max_distance_m: float = MAX_DISTANCE_M

    def __post_init__(self) -> None:
        for name in ("max_walk_s", "max_distance_m"):
            value = getattr(self, name)
            if not (math.isfinite(value) and value > 0):
                raise ValueError(f"--{name.replace('_', '-')} must be a finite number > 0, got {value!r}")

    def problem(self, sequence) -> str | None:
        """Why this robot does not walk `sequence` (a WalkSequence), or None. The distance is the commanded
        |forward_speed| · forward_s, an upper bound of what the gait walks (it clips the speed)."""
        distance = abs(sequence.forward_speed) * sequence.forward_s
        if sequence.duration > self.max_walk_s:
            return (f"the study's walk takes {sequence.duration:g} s, more than this robot's "
                    f"--max-walk-s {self.max_walk_s:g}")
        if distance > self.max_distance_m:
            return (f"the study's walk goes {distance:g} m forward ({sequence.forward_speed:g} m/s for "
                    f"{sequence.forward_s:g} s), more than this robot's --max-distance-m {self.max_distance_m:g}")
        return None

    def describe(self) -> str:
        return f"walks of at most {self.max_walk_s:g} s and {self.max_distance_m:g} m"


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
