"""Baselines for the sample-efficiency benchmark.

- Single-fidelity ES: the same MF-ES class asked for "real" only (Hennig & Schuler 2012 on J_real).
- Greedy random search (Rodriguez et al. 2018, "Random Search"): perturb the best point so far with
  uniform noise, x' = clip(x_best + r ⊙ U(−1, 1)^d · (high − low)), keep x' when it is better.
"""
from __future__ import annotations

from typing import Any

import numpy as np

from .api import MultiFidelityEntropySearch, Suggestion


class SingleFidelityEntropySearch:
    """ES on the real fidelity alone: MultiFidelityEntropySearch with costs {"real": w}."""

    def __init__(self, bounds: Any, cost: float = 1.0, seed: int = 0, **options: Any):
        self.opt = MultiFidelityEntropySearch(bounds, {"real": float(cost)}, seed, **options)

    def ask(self) -> Suggestion:
        return self.opt.ask(fidelity="real")

    def tell(self, x: Any, y: float, fell: bool = False) -> None:
        self.opt.tell(x, "real", y, fell=fell)

    def recommend(self) -> tuple[np.ndarray, float, float]:
        return self.opt.recommend()


class GreedyRandomSearch:
    """The paper's random search: start uniform at random, then corrupt the best guess with uniform noise."""

    def __init__(self, bounds: Any, seed: int = 0, radius: float = 0.1):
        self.bounds = np.asarray(bounds, dtype=float)
        if not 0.0 < radius <= 1.0:
            raise ValueError("radius must be in (0, 1] (a fraction of each range)")
        self.radius = radius
        self.rng = np.random.default_rng(seed)
        self.best_x: np.ndarray | None = None
        self.best_y = np.inf

    def ask(self) -> np.ndarray:
        lo, hi = self.bounds[:, 0], self.bounds[:, 1]
        if self.best_x is None:
            return lo + self.rng.uniform(size=len(lo)) * (hi - lo)
        step = self.radius * self.rng.uniform(-1.0, 1.0, size=len(lo)) * (hi - lo)
        return np.clip(self.best_x + step, lo, hi)

    def tell(self, x: np.ndarray, y: float) -> None:
        if y < self.best_y:
            self.best_x, self.best_y = np.asarray(x, float).copy(), float(y)

    def recommend(self) -> tuple[np.ndarray, float, float]:
        assert self.best_x is not None, "tell at least one point first"
        return self.best_x.copy(), self.best_y, 0.0
