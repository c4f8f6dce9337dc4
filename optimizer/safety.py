"""Where a real trial may go: the safe set of the real robot.

A fall of the real robot is what the tool must not cause, and the places where it falls are often the
places the simulator likes (the reality gap is largest where the gains are most aggressive). The fall
classifier alone (`FallModel`) learns a gap-only fall only after the robot has fallen there. So real
candidates are restricted, as in SafeOpt (Sui et al. 2015; Berkenkamp et al. 2016, "Safe controller
optimization for quadrotors with Gaussian processes"), to the set where the GP of the real cost is
confident that the walk stays well below a fall's cost:

    S = {x : μ_real(x) + β σ_real(x) ≤ J_safe  and  ‖x − a‖ ≤ r for some a ∈ A} ∪ S₀,

with μ_real, σ_real the posterior of J_real = J_sim + ε given the told trials only (a pending trial has
no value yet and must not make a point look known), J_safe a cost no stable walk reaches and every fall
exceeds, β the confidence (β = 3: P(J_real > J_safe) ≤ 0.14 % under the model), and S₀ the study's safe
starting gains (typically the expert's: gains known to walk), A the anchors: S₀ and the real trials
that stood, r the largest step from them (a fraction of each parameter's range, unit-cube distance).
Before any real trial σ_real ≥ σ_ε everywhere, so S = S₀: the robot's first walk is at known-safe gains,
and the set grows outwards from the real trials that stood, by as much as their evidence allows. A fall
inside S raises μ_real nearby and shrinks S there.

Why the step r as well as the bound: the costs jump at a fall (a walk costs 20–40, a fall 100), which a
smooth GP cannot foresee, and with a heavy-tailed kernel (RQ, α = 0.25) one real walk that went better
than the simulator predicted lowers μ_real far away. Measured on ankle2d (experiment harness, 2 seeds,
110 iterations): β = 2 without a step let the second real trial jump half the box onto the simulator's
plateau, where the robot fell (1 fall per seed); β = 3 without a step left the set so small that MF-ES
sent only 4–8 real trials and recommended gains 14–59 % worse than the real optimum. With the step r =
0.1, β = 3 instead of 2 (4 seeds, 150 iterations) changed nothing: 5 falls in 100 real trials either way.

What the set cannot see: on the emulated robot some gains next to the real optimum fall in a fraction
of walks, abruptly (a pitch oscillation that grows within a second out of an ordinary walk), while the
walks that stand there cost no more than elsewhere. Falls in 30 walks (`evaluate_direct`, the same
seeds): expert (0.1, 0.05) 0, optimum (0.5, 0.1) 0, (0.6, 0.08) 0, (0.63, 0.15) 0, (0.67, 0.07) 3
(the walks that stood: 28.6), (0.75, 0.05) 9 (29.3), (0.85, 0.1) 1, (1.0, 0.1) 5, (1.0, 0.15) 1. A
walk that stood there looks safe to a cost model; only a fall tells, and the fall classifier learns
from a handful of them. With the uniform
starts alone 7 of MF-ES's 13 falls in 250 real trials (10 seeds) were there; with `sample_near` 1 of 5,
and 4 at the cliff where the simulator's plateau begins (K_P ≈ 1, K_D ≈ 0.1), one step past a walk that
stood.

With an anchor margin m the set grows only from the real trials that stood and walked well: A is S₀
and the trials a with μ_real(a) ≤ min_b μ_real(b) + m (b over S₀ and the trials that stood). Walks get
worse towards a cliff before the robot falls there (at K_D = 0.1 their mean cost rises from 24 at
K_P = 0.5 to 34 at 1.1), while the simulator may still promise better beyond: without the margin each
walk that stood there is a new anchor one step nearer the cliff. μ_real rather than the walk's own
cost, because the minimum of single noisy walks is a lucky one (σ ≈ 3.5 per walk).

A candidate that the pre-trial check refused (it fell in the pessimistic simulation,
workers/sim/safety_check.py) leaves S with a ball of radius r/2 around it (without a step, of
REFUSED_RADIUS): the acquisition's argmax barely moves when nothing but a fall label changed, and asking
the same gains again would be refused again.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

REFUSED_RADIUS = 0.05  # unit cube: the ball a refused candidate leaves S with where no step r sets it (r/2)


@dataclass(frozen=True)
class SafeRealRegion:
    """S = {x : μ_real + β σ_real ≤ J_safe} ∪ S₀. `seeds` are S₀ in unit-cube coordinates (m, d)."""

    max_cost: float  # J_safe
    beta: float = 3.0  # β
    seeds: np.ndarray = field(default_factory=lambda: np.empty((0, 0)))
    step: float | None = None  # r; None: no limit
    anchor_margin: float | None = None  # m: grow only from stood trials with μ_real ≤ best + m; None: all

    def __post_init__(self) -> None:
        if not np.isfinite(self.max_cost):
            raise ValueError(f"the safe cost limit must be finite, got {self.max_cost!r}")
        if not (np.isfinite(self.beta) and self.beta >= 0):
            raise ValueError(f"the safety confidence β must be ≥ 0, got {self.beta!r}")
        if self.step is not None and not (np.isfinite(self.step) and self.step > 0):
            raise ValueError(f"the safe step must be > 0, got {self.step!r}")
        if self.anchor_margin is not None and not (np.isfinite(self.anchor_margin) and self.anchor_margin >= 0):
            raise ValueError(f"the anchor margin must be ≥ 0, got {self.anchor_margin!r}")
        seeds = np.asarray(self.seeds, float)
        if seeds.size and (seeds.ndim != 2 or np.any(seeds < 0) or np.any(seeds > 1)):
            raise ValueError("safe starting points must lie inside the bounds")

    def upper_bound(self, post, u: np.ndarray) -> np.ndarray:
        """μ_real(u) + β σ_real(u) under `post` (the told-data posterior)."""
        m, v = post.mean_var(np.atleast_2d(u), 1.0)
        return m + self.beta * np.sqrt(np.maximum(v, 0.0))

    def growing(self, post, stood: np.ndarray | None) -> np.ndarray | None:
        """The stood real trials the set may grow from: with an anchor margin m only those whose
        μ_real(a) ≤ min_{b ∈ A} μ_real(b) + m under `post` (b over S₀ and every trial that stood)."""
        if self.anchor_margin is None or stood is None or not np.size(stood):
            return stood
        a = np.atleast_2d(stood)
        m_stood = post.mean_var(a, 1.0)[0]
        best = float(m_stood.min())
        if self.seeds.size:
            best = min(best, float(post.mean_var(self.seeds, 1.0)[0].min()))
        return a[m_stood <= best + self.anchor_margin]

    def anchors(self, stood: np.ndarray | None) -> np.ndarray:
        """A: S₀ and the real trials that stood (unit cube), the centres the step r is measured from."""
        parts = [np.atleast_2d(a) for a in (self.seeds, stood) if a is not None and np.size(a)]
        return np.vstack(parts) if parts else np.empty((0, self.seeds.shape[-1]))

    def sample_near(self, rng: np.random.Generator, stood: np.ndarray | None, n: int = 128) -> np.ndarray:
        """n candidates drawn uniformly from the balls of radius r around the anchors (clipped to the cube).

        The acquisition's uniform starts almost never land there once d > 2 — a ball of radius 0.1 holds
        3 % of the unit square but 0.05 % of the 4-cube — so without these the only real candidates the
        optimizer saw in 4D were S₀ itself."""
        a = self.anchors(stood)
        d = a.shape[1]
        if self.step is None or not len(a) or n < 1:
            return np.empty((0, d))
        centres = a[rng.integers(len(a), size=n)]
        direction = rng.normal(size=(n, d))
        direction /= np.maximum(np.linalg.norm(direction, axis=1, keepdims=True), 1e-12)
        radius = self.step * rng.uniform(size=(n, 1)) ** (1.0 / d)
        return np.clip(centres + radius * direction, 0.0, 1.0)

    def contains(self, post, u: np.ndarray, stood: np.ndarray | None = None,
                 refused: np.ndarray | None = None) -> np.ndarray:
        """Boolean mask: which points u (C, d) are in S without S₀ (bound and step); `stood`: the unit-cube
        points of the real trials that did not fall (with S₀, the anchors of the step); `refused`: the
        unit-cube points the pre-trial check refused (none within r/2 of them, REFUSED_RADIUS without r)."""
        u = np.atleast_2d(u)
        ok = self.upper_bound(post, u) <= self.max_cost
        if self.step is not None:
            a = self.anchors(stood)
            if not len(a):
                return np.zeros(len(u), bool)
            near = ((u[:, None, :] - a[None, :, :]) ** 2).sum(-1).min(1) <= self.step ** 2
            ok &= near
        if refused is not None and np.size(refused):
            ok &= outside_balls(u, refused, self.refused_radius)
        return ok

    @property
    def refused_radius(self) -> float:
        """The radius of the ball a refused candidate keeps out of S: r/2, or REFUSED_RADIUS without a step."""
        return self.step / 2 if self.step is not None else REFUSED_RADIUS


def outside_balls(u: np.ndarray, centres: np.ndarray, radius: float) -> np.ndarray:
    """Boolean mask: which points u (C, d) lie farther than `radius` from every centre (m, d), unit cube."""
    u, c = np.atleast_2d(u), np.atleast_2d(centres)
    return ((u[:, None, :] - c[None, :, :]) ** 2).sum(-1).min(1) > radius ** 2
