"""Two-fidelity test functions (REFERENCE.md §2), to minimize. Fidelity `sim` = low, `real` = high.

Forrester (Forrester et al. 2008), x ∈ [0, 1]:
    f_hi(x) = (6x − 2)² sin(12x − 4),   f_lo(x) = 0.5 f_hi(x) + 10 (x − 0.5) + 5.
Branin, two fidelities (Dong et al. 2015), x₁ ∈ [−5, 10], x₂ ∈ [0, 15]:
    b(x) = (x₂ − 5.1/(4π²) x₁² + 5/π x₁ − 6)² + 10 (1 − 1/(8π)) cos x₁ + 10,
    f_hi = b(x) − 22.5 x₂,   f_lo = b(0.7 x₁, 0.7 x₂) − 15.75 x₂ + 20 (0.9 + x₁)² − 50.
All functions take x of shape (..., d) and return shape (...).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np


def forrester_high(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)[..., 0]
    return (6.0 * x - 2.0) ** 2 * np.sin(12.0 * x - 4.0)


def forrester_low(x: np.ndarray) -> np.ndarray:
    x1 = np.asarray(x, dtype=float)[..., 0]
    return 0.5 * forrester_high(x) + 10.0 * (x1 - 0.5) + 5.0


def _branin(x1: np.ndarray, x2: np.ndarray) -> np.ndarray:
    b, c, r, s, t = 5.1 / (4 * np.pi**2), 5.0 / np.pi, 6.0, 10.0, 1.0 / (8 * np.pi)
    return (x2 - b * x1**2 + c * x1 - r) ** 2 + s * (1 - t) * np.cos(x1) + s


def branin_high(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    return _branin(x[..., 0], x[..., 1]) - 22.5 * x[..., 1]


def branin_low(x: np.ndarray) -> np.ndarray:
    x = np.asarray(x, dtype=float)
    x1, x2 = x[..., 0], x[..., 1]
    return _branin(0.7 * x1, 0.7 * x2) - 15.75 * x2 + 20.0 * (0.9 + x1) ** 2 - 50.0


@dataclass(frozen=True)
class TwoFidelityFunction:
    name: str
    bounds: tuple[tuple[float, float], ...]
    low: Callable[[np.ndarray], np.ndarray]  # fidelity "sim"
    high: Callable[[np.ndarray], np.ndarray]  # fidelity "real"
    x_opt_high: tuple[float, ...]
    f_opt_high: float

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(f"x{i + 1}" for i in range(len(self.bounds)))

    def __call__(self, x: np.ndarray, fidelity: str) -> np.ndarray:
        if fidelity == "sim":
            return self.low(x)
        if fidelity == "real":
            return self.high(x)
        raise ValueError(f"unknown fidelity {fidelity!r}: expected 'sim' or 'real'")


FUNCTIONS: dict[str, TwoFidelityFunction] = {
    "forrester": TwoFidelityFunction(
        "forrester", ((0.0, 1.0),), forrester_low, forrester_high, (0.757249,), -6.020740
    ),
    "branin": TwoFidelityFunction(
        "branin", ((-5.0, 10.0), (0.0, 15.0)), branin_low, branin_high, (-3.78609, 15.0), -333.9160
    ),
}
