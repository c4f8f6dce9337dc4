"""Entropy-based stopping (Rodriguez et al. 2018, "Termination Criteria").

The filtered relative entropy at iteration t with velocity factor 0 < v < 1,
    F_t = (1 − v) E[ΔH(x_{t−1})] + v E[ΔH(x_t)],
(E[ΔH(x_0)] := E[ΔH(x_1)]) stops the search once F_t < threshold, but only after `min_iterations`
(a poor prior mean can make ΔH small right at the start); `max_iterations` is the backstop when the
threshold is never reached.

`min_real_trials` does for the robot what `min_iterations` does for the start: the criterion may stop a
study only once that many real trials are told. Once the simulations are spent the asks are over the real
safe set alone, and while that set is still small (a few step balls around the first walks) every point in
it tells little about the minimum, so ΔH is small because the robot may not yet go where the answer is,
not because the answer is known. Measured on arm_ankle4d (experiment harness, 200 iterations, threshold
0.002): without the floor seed 0 stopped after 3 real trials, recommending gains 13.8 % better than the
expert's, where seed 1, not stopped, reached 30.8 % after 35.

E[ΔH(x_t)] is the gain of the fidelity the choice argmax ΔH_i/w_i picked, also when that fidelity cannot
run (its budget spent: `ask(available=...)`, `Suggestion.stop_value`), so that the criterion means the
same in the paper's sequential loop and in the daemon, whose parallel sims spend their budget while the
robot has walked a few times.
"""
from __future__ import annotations

from dataclasses import dataclass, field


@dataclass
class EntropyTermination:
    threshold: float = 1e-3
    velocity: float = 0.9
    min_iterations: int = 20
    max_iterations: int = 300
    min_real_trials: int = 0
    values: list[float] = field(default_factory=list)  # E[ΔH(x_t)] of the chosen points
    filtered: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not 0.0 < self.velocity < 1.0:
            raise ValueError("termination velocity v must be in (0, 1)")
        if self.min_iterations < 0 or self.max_iterations < self.min_iterations:
            raise ValueError("need 0 <= min_iterations <= max_iterations")
        if self.min_real_trials < 0:
            raise ValueError("min_real_trials must be >= 0")

    def update(self, delta_h: float) -> float:
        """Record E[ΔH(x_t)] of the chosen point; returns F_t."""
        prev = self.values[-1] if self.values else delta_h
        self.values.append(float(delta_h))
        f = (1.0 - self.velocity) * prev + self.velocity * float(delta_h)
        self.filtered.append(f)
        return f

    def forget(self, i: int) -> None:
        """Drop the i-th recorded E[ΔH] (an ask that was not run); the filtered values after it are those
        of the remaining sequence, the same numbers `update` would have given it."""
        del self.values[i]
        del self.filtered[i]
        v = self.velocity
        for k in range(i, len(self.values)):
            prev = self.values[k - 1] if k else self.values[k]
            self.filtered[k] = (1.0 - v) * prev + v * self.values[k]

    def should_stop(self, iterations: int, real_trials: int | None = None) -> bool:
        """iterations: told trials; real_trials: told real trials (None: a study without a robot)."""
        if iterations >= self.max_iterations:
            return True
        if iterations < self.min_iterations or not self.filtered:
            return False
        if real_trials is not None and real_trials < self.min_real_trials:
            return False
        return self.filtered[-1] < self.threshold
