"""The last check before a real trial: the candidate gains walked M times in a pessimistic simulation.

The real robot's safe set (optimizer/safety.py) grows from walks that stood, and a walk that stood says
nothing about a fall one step further: on the emulated robot the walks before MF-ES's falls cost 24–28,
as good as at the optimum, and no statistic of them announced the cliff (README, "The paper's
experiments"). The nominal simulator does not fall there either (0 of 8 walks along K_D = 0.1 up to
K_P = 1.05). What it lacks is known, though: the robot's command latency — the CM730 bus and the
servos' own delay, 3 control cycles (30 ms) on the robot the fake robot emulates, none in the nominal
simulator. With that latency alone, and nothing else of the reality gap, the simulator falls where the
emulated robot falls (8 walks each, ankle2d; real: `evaluate_direct`, 30 walks):

    gains (K_P, K_D)      nominal sim   sim + 3 cycles   emulated robot
    (0.5, 0.1) optimum    0/8           0/8              0/30
    (0.85, 0.1)           0/8           0/8              1/30
    (0.95, 0.1)           0/8           2/8              2/8 (at 1.0: 5/30)
    (1.05, 0.1)           0/8           1/8              4/8
    (0.67, 0.07)          0/8           2/8              3/30
    (0.75, 0.05)          0/8           5/8              9/30

So before a real trial the gains walk M times with the study's `[safety.check] sim` changes (SimConfig
fields); with more than `max_falls` falls the robot does not walk: the optimizer is told the candidate
was refused (`MultiFidelityEntropySearch.tell_refused`) and asks again. The check costs M simulated walks
(≈ 0.5 s each) per real trial and a false refusal (a safe point refused) costs only that point; a
fall costs the robot. Walks are seeded from the trial's seed, so a check is reproducible.

Measured, it did not help on ankle2d (10 seeds; README, "Safety of the robot"): it kept the robot off the
cliff and the low-D gains, and the robot's trials went to larger D gains, where the latency simulation
does not fall and the robot falls now and then — 4 falls in 148–162 real trials instead of 2 in 140. The
shipped studies leave it off.
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from simreal.workers.gait.scenarios import Scenario


@dataclass(frozen=True)
class CheckResult:
    """M walks of the pessimistic simulation at one candidate."""

    walks: int
    falls: int
    max_falls: int
    costs: tuple[float, ...]
    wall_seconds: float

    @property
    def passed(self) -> bool:
        return self.falls <= self.max_falls

    def describe(self) -> str:
        verdict = "passed" if self.passed else "refused"
        return f"{verdict}: {self.falls} of {self.walks} walks fell in the pessimistic simulation"


def pessimistic_config(changes: dict[str, Any] | None):
    """The SimConfig with the study's changes (TOML lists become the tuples SimConfig holds); TypeError for
    an unknown field, ValueError for a bad value."""
    from simreal.workers.sim.pybullet_plant import SimConfig

    return SimConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in (changes or {}).items()})


class SimSafetyCheck:
    """Runs the check; `runner` is a SimTrialRunner (one process: its walks take a core for ≈ M · 0.5 s)."""

    def __init__(self, repeats: int = 8, max_falls: int = 0, sim: dict[str, Any] | None = None,
                 runner=None) -> None:
        from simreal.workers.sim.trial import SimTrialRunner

        if repeats < 1 or not 0 <= max_falls < repeats:
            raise ValueError(f"need repeats ≥ 1 and 0 ≤ max_falls < repeats, got {repeats}, {max_falls}")
        self.repeats, self.max_falls = int(repeats), int(max_falls)
        self.sim_config = pessimistic_config(sim)
        self.runner = runner or SimTrialRunner(1)

    @classmethod
    def from_study(cls, study) -> "SimSafetyCheck | None":
        c = study.safety_check
        return None if c is None else cls(c.repeats, c.max_falls, c.sim)  # fall_evidence: the optimizer's

    def run(self, scenario: Scenario | str, params: dict[str, float], seed: int) -> CheckResult:
        r = self.runner.run(scenario, params, repeats=self.repeats, seed=int(seed), sim_config=self.sim_config)
        return CheckResult(walks=self.repeats, falls=int(sum(r["fell_repeats"])), max_falls=self.max_falls,
                           costs=tuple(float(c) for c in r["costs"]), wall_seconds=float(r["wall_seconds"]))

    def close(self) -> None:
        self.runner.close()
