"""The paper's walking sequence: walk on the spot for `on_spot_s` (3 s), then forward at `forward_speed`
for `forward_s`; the velocity command at time t is

    v(t) = (0, 0, 0)                  for t < on_spot_s
    v(t) = (forward_speed, 0, 0)      for on_spot_s ≤ t < on_spot_s + forward_s

The gait's acceleration limit smooths the step change. The paper walked at 0.3 m/s. Our model's shipped
default `DEFAULT_FORWARD_SPEED` is the fastest it sustains reliably, measured open loop with the default
noise and pushes: no fall in 20 seeds at the study numerics (5 ms, 30 solver iterations) and none in 10
at the finer 5 ms / 50 and 2.5 ms / 50 (1 ms / 50: 1 of 10, at 9.8 s), so that the walk does not hinge on
the solver's numerical damping. At 0.35 m/s 2.5 ms / 50 fell 3/10 and 1 ms / 50 4/10, although the study
numerics alone walked 0.35 10/10, 0.45 10/10 and 0.55 8/10.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

from simreal.workers.gait.open_loop import GaitConfig

MAX_PHASE_S = 300.0  # longest phase a sequence may ask for: a walk must end (inf or nan would never)
# m/s: the gait's top speed, at which it clips the command; a faster one would walk at this speed unsaid (the
# model sustains less, see above: a bound against nonsense, not a tuning)
MAX_SPEED = GaitConfig().max_speed[0]
DEFAULT_FORWARD_SPEED = 0.3  # m/s; measured as above (= the paper's speed)
DEFAULT_ON_SPOT_S = 3.0
DEFAULT_FORWARD_S = 7.0


def _is_number(value: object) -> bool:
    """An int or float, not a bool (True would pass for 1 s or 1 m/s: a flag put in the wrong key)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool)


@dataclass(frozen=True)
class WalkSequence:
    on_spot_s: float = DEFAULT_ON_SPOT_S
    forward_speed: float = DEFAULT_FORWARD_SPEED
    forward_s: float = DEFAULT_FORWARD_S

    def __post_init__(self) -> None:
        for name in ("on_spot_s", "forward_s"):
            value = getattr(self, name)
            if not (_is_number(value) and math.isfinite(value) and 0 <= value <= MAX_PHASE_S):
                raise ValueError(f"{name} must be a number of seconds in [0, {MAX_PHASE_S:g}], got {value!r}")
        speed = self.forward_speed
        if not (_is_number(speed) and math.isfinite(speed) and abs(speed) <= MAX_SPEED):
            raise ValueError(f"forward_speed must be a number of m/s in [−{MAX_SPEED:g}, {MAX_SPEED:g}] (the "
                             f"gait's top speed), got {speed!r}")
        if self.duration <= 0:
            # a walk of no cycle costs ≈ 0 + ν(x), far below any walk: recorded, it would pass for the optimum
            raise ValueError(f"on_spot_s + forward_s must be > 0 s (a walk of at least one cycle), got "
                             f"{self.on_spot_s!r} + {self.forward_s!r}")

    @property
    def duration(self) -> float:
        """Total length of the sequence (s)."""
        return self.on_spot_s + self.forward_s

    def command(self, t: float) -> tuple[float, float, float]:
        """Velocity command (v_x m/s, v_y m/s, v_yaw rad/s) at time t (s) since the sequence started."""
        if self.on_spot_s <= t < self.duration:
            return (self.forward_speed, 0.0, 0.0)
        return (0.0, 0.0, 0.0)

    def is_done(self, t: float) -> bool:
        return t >= self.duration
