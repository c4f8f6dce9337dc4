"""Global maximization of a batched acquisition over the unit cube, per fidelity.

a*(δ) = argmax_x α(x, δ): one vectorized evaluation of α at many starts (uniform random points plus any
given points, e.g. the representers, which sit where p_min has mass), then a batched compass search
(pattern search, Torczon 1997) from the best few starts: each step tries x ± h e_i for every coordinate i
and every start at once, moves to the best improving neighbour, and halves h when none improves. No
gradients are needed (ΔH under common random numbers is smooth but its gradient is not worth coding).
"""
from __future__ import annotations

from typing import Callable

import numpy as np

# fn(x (C, d), fidelities) -> values (C, len(fidelities))
BatchAcquisition = Callable[[np.ndarray, tuple[float, ...]], np.ndarray]
# mask(x (C, d)) -> bool (C,): points allowed for this fidelity
Feasibility = Callable[[np.ndarray], np.ndarray]


def maximize(
    fn: BatchAcquisition,
    dim: int,
    rng: np.random.Generator,
    fidelities: tuple[float, ...],
    extra_starts: np.ndarray | None = None,
    n_starts: int = 256,
    n_local: int = 4,
    iters: int = 10,
    step: float = 0.1,
    feasible: dict[float, Feasibility] | None = None,
) -> dict[float, tuple[np.ndarray, float]]:
    """Best (x, value) per fidelity; value −inf when no feasible point was found."""
    starts = rng.uniform(size=(n_starts, dim))
    if extra_starts is not None and len(extra_starts):
        starts = np.vstack([starts, np.clip(extra_starts, 0.0, 1.0)])
    values = fn(starts, fidelities)
    feasible = feasible or {}
    out: dict[float, tuple[np.ndarray, float]] = {}
    for j, d in enumerate(fidelities):
        ok = feasible.get(d)
        vals = values[:, j].copy()
        if ok is not None:
            vals[~ok(starts)] = -np.inf
        order = np.argsort(-vals)[:n_local]
        order = order[np.isfinite(vals[order])]
        if len(order) == 0:
            out[d] = (starts[0].copy(), -np.inf)
            continue
        x, v = _compass(fn, d, starts[order].copy(), vals[order].copy(), iters, step, ok)
        best = int(np.argmax(v))
        out[d] = (x[best], float(v[best]))
    return out


def _compass(fn: BatchAcquisition, d: float, x: np.ndarray, v: np.ndarray, iters: int, step: float,
             ok: Feasibility | None) -> tuple[np.ndarray, np.ndarray]:
    k, dim = x.shape
    h = np.full(k, step)
    moves = np.vstack([np.eye(dim), -np.eye(dim)])  # (2d, d)
    for _ in range(iters):
        trial = np.clip(x[:, None, :] + h[:, None, None] * moves[None], 0.0, 1.0)  # (k, 2d, d)
        flat = trial.reshape(-1, dim)
        tv = fn(flat, (d,))[:, 0]
        if ok is not None:
            tv[~ok(flat)] = -np.inf
        tv = tv.reshape(k, 2 * dim)
        best = np.argmax(tv, axis=1)
        gain = tv[np.arange(k), best]
        better = gain > v
        x[better] = trial[np.arange(k), best][better]
        v[better] = gain[better]
        h[~better] *= 0.5
    return x, v
