"""The run's GP posterior rebuilt from the ledger, on grids and over time.

The optimizer holds no state beyond its tells (`simreal.optimizer.api`), so telling the done trials in
finish order with the run's seed gives the posterior the daemon had after its t-th result. On a grid of
points x (original units) the posterior of the real cost J_real(x) = J_sim(x) + ε(x) is

    μ(x, δ=1) = m(x, 1) + k((x, 1), A) α,     σ²(x, 1) = k((x, 1), (x, 1)) − v(x)ᵀ v(x)

(`Posterior.mean_var` in the unit cube; σ is the latent std, without observation noise).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from simreal.optimizer.api import MultiFidelityEntropySearch
from simreal.optimizer.daemon import make_optimizer
from simreal.report.run_data import RunData, TrialRow


def rebuild(run: RunData, upto: int | None = None, fidelities: tuple[str, ...] = ("sim", "real"),
            seed: int | None = None) -> MultiFidelityEntropySearch:
    """MF-ES told the first `upto` done trials (finish order) whose fidelity is in `fidelities`."""
    seed = run.seed if seed is None else seed
    opt = make_optimizer(run.study, seed)
    done = run.done if upto is None else run.done[:upto]
    for t in done:
        if t.fidelity in fidelities:
            opt.tell(run.x(t), t.fidelity, float(t.cost), fell=t.fell)
    return opt


def mean_std(opt: MultiFidelityEntropySearch, x: np.ndarray, fidelity: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Posterior mean and latent std of J at points x (m, d) in original units (δ = 1: the real cost)."""
    x = np.atleast_2d(np.asarray(x, float))
    lo, hi = opt.bounds[:, 0], opt.bounds[:, 1]
    u = np.clip((x - lo) / (hi - lo), 0.0, 1.0)
    m, v = opt.gp.posterior().mean_var(u, fidelity)
    return m, np.sqrt(v)


@dataclass(frozen=True)
class Slice:
    """A 2D grid through `center` over parameters (i, j): axes, and mean/std of J_real shaped (n_j, n_i)."""

    i: int
    j: int
    xs: np.ndarray
    ys: np.ndarray
    mean: np.ndarray
    std: np.ndarray
    center: np.ndarray


def grid_slice(opt: MultiFidelityEntropySearch, i: int, j: int, center: np.ndarray, n: int = 41) -> Slice:
    """Mean and std of J_real over parameters i, j with the others held at `center`."""
    b = opt.bounds
    xs, ys = np.linspace(b[i, 0], b[i, 1], n), np.linspace(b[j, 0], b[j, 1], n)
    gx, gy = np.meshgrid(xs, ys)
    pts = np.repeat(np.asarray(center, float)[None, :], gx.size, axis=0)
    pts[:, i], pts[:, j] = gx.ravel(), gy.ravel()
    m, s = mean_std(opt, pts)
    return Slice(i, j, xs, ys, m.reshape(gx.shape), s.reshape(gx.shape), np.asarray(center, float))


def line(opt: MultiFidelityEntropySearch, n: int = 201) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A 1D study: x, mean and std of J_real on n points."""
    xs = np.linspace(opt.bounds[0, 0], opt.bounds[0, 1], n)
    m, s = mean_std(opt, xs[:, None])
    return xs, m, s


def slice_pairs(dim: int) -> list[tuple[int, int]]:
    """Which parameter pairs to plot: the pair itself in 2D, consecutive pairs (P, D per action) beyond; with
    an odd number of parameters the last one is paired with the one before it, so every one is shown."""
    if dim < 2:
        return []
    pairs = [(k, k + 1) for k in range(0, dim - 1, 2)]
    if dim % 2:
        pairs.append((dim - 2, dim - 1))
    return pairs


def recommendation_history(run: RunData, checkpoints: int = 25) -> list[dict]:
    """The recommendation (argmin of the posterior mean of J_real) and its predicted mean ± std after t
    told trials, for about `checkpoints` values of t (always the last)."""
    done = run.done
    if not done:
        return []
    ts = sorted(set(np.linspace(1, len(done), min(checkpoints, len(done))).round().astype(int).tolist()))
    opt = make_optimizer(run.study, run.seed)
    out, told = [], 0
    for t in ts:
        for trial in done[told:t]:
            opt.tell(run.x(trial), trial.fidelity, float(trial.cost), fell=trial.fell)
        told = t
        x, mean, std = opt.recommend(run.study.max_fall_probability)
        out.append({"told": t, "real_told": sum(d.fidelity == "real" for d in done[:t]),
                    "x": [float(v) for v in x], "mean": mean, "std": std})
    return out


def in_safe_set(opt: MultiFidelityEntropySearch, x, max_fall_probability: float | None) -> bool | None:
    """Is x inside the robot's safe set of `opt`'s told data, fall gate included (or one of the safe starts
    that pass the gate)? None without a safe set. `recommend()` keeps to that set while it holds a point and
    otherwise takes the minimizer over the whole box: gains the robot was not allowed to walk."""
    if opt.safety is None:
        return None
    u = opt._to_unit(x)[None, :]
    feasible = opt._real_feasibility(max_fall_probability)
    if feasible is not None and bool(feasible(u)[0]):
        return True
    seeds = opt._gated_seeds(max_fall_probability)
    return bool(len(seeds) and np.any(np.all(np.abs(seeds - u) <= 1e-9, axis=1)))


def trial_points(trials: list[TrialRow], run: RunData, fidelity: str) -> np.ndarray:
    pts = [run.x(t) for t in trials if t.fidelity == fidelity]
    return np.array(pts).reshape(-1, len(run.names))
