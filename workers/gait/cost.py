"""The cost of one walk (Rodriguez, Brandenburger & Behnke 2018, "Cost Function").

Stability of the studied plane i (sagittal → fused pitch, lateral → fused roll) over the walk [0, T]:

    S_i = c · ∫₀ᵀ ‖e_P,i‖₁ dt ≈ c · Σ_n |e_P,i[n]|·Δt

with the time unit c = 1/Δt (Δt = 0.01 s, the control cycle) by default, i.e. S in rad·cycles = Σ_n |e_P|.
This puts S on the paper's scale (its sim prior mean μ_sim = 53.35, costs 9–16 with a penalty of up to
s = 7.5; in rad·s our costs would be ≈ 0.3 and ν would be the whole landscape).

Penalty on the parameters x ∈ [0, x_max] (logistic, λ = 0.75, s = 7.5, γ = 6 in the paper):

    ν(x) = s / (1 + exp(−γ (‖x‖₂ − λ ‖x_max‖₂)))

One walk's cost J = S_i + ν(x); a sim trial's cost is the mean of S_i over N repeats plus ν(x)
(`trial_cost`).

Falls. A walk that falls at t_f < T is ended there, and its stability term is replaced by the bounded
fall cost (`FallCost`):

    S_fall = F₀ + r·(T − t_f) + min(S_i(t_f), r·t_f)         ∈ [F₀, F₀ + r·T]

i.e. a fixed offset F₀ plus the rest of the sequence "walked" at the worst rate r (rad), so an earlier
fall never costs less, and every fall costs at least F₀ (chosen above the stability of a completed walk,
per scenario). In practice a fall costs the bound: a walk on its way to a fall accumulates S faster than
r (measured on ankle2d: 11–13 per s against r = 6, so min(S_i(t_f), r·t_f) = r·t_f and S_fall = F₀ + r·T
whatever t_f). The bound lets a GP model the cost; the fall flag travels with the result so that an
optimizer can model falls apart.

A fall is detected (`FallThresholds`) when |fused pitch| or |fused roll| exceeds its threshold, the
fused-angle hemisphere flips, or the trunk height (where the plant knows it) drops below a minimum.
"""
from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Penalty:
    """ν(x) = s / (1 + exp(−γ(‖x‖₂ − λ‖x_max‖₂))), the paper's logistic parameter penalty."""

    lam: float = 0.75
    s: float = 7.5
    gamma: float = 6.0

    def __call__(self, x: np.ndarray, x_max: np.ndarray) -> float:
        x, x_max = np.asarray(x, float), np.asarray(x_max, float)
        if x.shape != x_max.shape:
            raise ValueError(f"x has shape {x.shape}, x_max {x_max.shape}")
        z = -self.gamma * (np.linalg.norm(x) - self.lam * np.linalg.norm(x_max))
        return float(self.s / (1.0 + math.exp(min(z, 700.0))))


PAPER_PENALTY = Penalty()


@dataclass(frozen=True)
class FallThresholds:
    pitch: float = 0.6  # rad, |fused pitch| beyond this is a fall
    roll: float = 0.5  # rad
    min_trunk_height: float | None = 0.35  # m; None: no height check

    def fell(self, pitch: float, roll: float, hemisphere: bool, trunk_height: float | None) -> str | None:
        """The reason of a fall, or None."""
        if not hemisphere:
            return "upside down (fused hemisphere flipped)"
        if abs(pitch) > self.pitch:
            return f"|fused pitch| {abs(pitch):.3f} > {self.pitch} rad"
        if abs(roll) > self.roll:
            return f"|fused roll| {abs(roll):.3f} > {self.roll} rad"
        if self.min_trunk_height is not None and trunk_height is not None and trunk_height < self.min_trunk_height:
            return f"trunk height {trunk_height:.3f} < {self.min_trunk_height} m"
        return None


@dataclass(frozen=True)
class FallCost:
    """S_fall = F₀ + r·(T − t_f) + min(S(t_f), r·t_f), bounded by F₀ + r·T."""

    offset: float = 40.0  # F₀, in units of S
    rate: float = 6.0  # r, units of S per second: the worst rate credited for the rest of the sequence

    def __call__(self, stability_so_far: float, t_fall: float, duration: float) -> float:
        t_fall = min(max(t_fall, 0.0), duration)
        return self.offset + self.rate * (duration - t_fall) + min(stability_so_far, self.rate * t_fall)

    def bound(self, duration: float) -> float:
        return self.offset + self.rate * duration


class StabilityIntegral:
    """S = c · Σ |e_P[n]|·dt, accumulated one cycle at a time (c = 1/dt by default: rad·cycles)."""

    def __init__(self, dt: float, time_unit: float | None = None) -> None:
        self.dt = dt
        self.scale = dt * (1.0 / dt if time_unit is None else time_unit)
        self.value = 0.0

    def add(self, e_p: float) -> None:
        self.value += abs(e_p) * self.scale


def walk_stability(stability: float, fell: bool, t_end: float, duration: float, fall_cost: FallCost) -> float:
    """One walk's stability term: S, or S_fall if the walk fell at t_end."""
    return fall_cost(stability, t_end, duration) if fell else stability


def trial_cost(stabilities: list[float], x: np.ndarray, x_max: np.ndarray,
               penalty: Penalty = PAPER_PENALTY) -> tuple[float, float]:
    """J̄ = (1/N) Σ S_k + ν(x); returns (J̄, ν(x))."""
    if not stabilities:
        raise ValueError("a trial needs at least one repeat")
    nu = penalty(x, x_max)
    return float(np.mean(stabilities)) + nu, nu
