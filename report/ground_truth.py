"""The real optimum refined by a direct search on the fake robot, for when the dense grid is too coarse.

A G^d grid is a poor ground truth in 4D (4⁴ points: its real arg-min walked 35.1 ± 24.5, worse than the
expert's gains) and only approximate in 2D (7 × 7: real-only ES found gains that walked 23.6 against the
grid optimum's 24.2). So, optionally, the best set the experiment has walked (the grid's arg-min or any
method's final gains, by the mean of its final walks) is refined by bounded Nelder–Mead on the fake
robot itself:

    x* = argmin_x  J̄_R(x) = (1/R) Σ_k J_real(x; seed_k),

with the same R walk seeds at every x (common random numbers: the difference between two points is not
drowned in walk-to-walk noise, and the objective is a deterministic function that Nelder–Mead can
follow). x* is then walked on the experiment's final-walk seeds, which the search never saw, so its
reported cost is not biased by the search's selection. Every evaluation is cached (OUT/refine.json), and
Nelder–Mead is deterministic, so an interrupted refinement resumes where it stopped.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from simreal.report.walk_pool import spawn_pool

REFINE_SEED0 = 900_000  # disjoint from the grid (500 000 + 1000 i) and final-walk (700 000 + k) seeds
INITIAL_STEP = 0.1  # of each range: the first simplex's size, the safe set's step


def refine_optimum(scenario_name: str, start: dict[str, float], walks_per_point: int, max_evals: int,
                   jobs: int, cache: Path, log=print) -> dict[str, Any]:
    """Nelder–Mead from `start` on J̄_R; returns {"params", "cost" (J̄_R), "start", "evaluations"}."""
    from scipy.optimize import minimize

    from simreal.report.experiment import _walks_job, _write_json
    from simreal.workers.gait.scenarios import get_scenario

    scenario = get_scenario(scenario_name)
    names = list(scenario.names)
    lo, hi = np.array(list(scenario.bounds.values()), float).T
    key = {"scenario": scenario_name, "start": start, "walks": walks_per_point, "seed0": REFINE_SEED0}
    rows: list[dict] = []
    if cache.is_file():
        old = json.loads(cache.read_text())
        if old.get("key") == json.loads(json.dumps(key)):
            rows = old["evaluations"]
    done = {e["id"]: e["cost"] for e in rows}
    pool = spawn_pool(max(1, jobs))  # one pool for the whole search

    def objective(u: np.ndarray) -> float:
        u = np.clip(u, 0.0, 1.0)
        x = lo + u * (hi - lo)
        params = dict(zip(names, map(float, x)))
        ident = json.dumps([round(v, 12) for v in u.tolist()])
        if ident not in done:
            walked = [w[0] for w in pool.map(_walks_job, [("real", scenario_name, params, REFINE_SEED0 + k, 1)
                                                         for k in range(walks_per_point)], chunksize=1)]
            done[ident] = float(np.mean([w["cost"] for w in walked]))
            rows.append({"id": ident, "params": params, "cost": done[ident],
                         "falls": int(sum(w["fell"] for w in walked))})
            _write_json(cache, {"key": key, "evaluations": rows})
            log(f"  refine {len(done)}/{max_evals}: {_fmt(params)} → {done[ident]:.2f}")
        return done[ident]

    u0 = (np.array([start[n] for n in names], float) - lo) / (hi - lo)
    simplex = [u0] + [np.clip(u0 + INITIAL_STEP * e * (1 if u0[i] + INITIAL_STEP <= 1 else -1), 0, 1)
                      for i, e in enumerate(np.eye(len(names)))]
    try:
        res = minimize(objective, u0, method="Nelder-Mead", bounds=[(0.0, 1.0)] * len(names),
                       options={"maxfev": max_evals, "initial_simplex": np.array(simplex), "xatol": 1e-3,
                                "fatol": 0.05})
        u = np.clip(res.x, 0.0, 1.0)
        cost = float(objective(u))
        pool.close()
    finally:
        pool.terminate()
        pool.join()
    best = dict(zip(names, map(float, lo + u * (hi - lo))))
    return {"params": best, "cost": cost, "start": start, "evaluations": len(done)}


def _fmt(params: dict[str, float]) -> str:
    return "(" + ", ".join(f"{v:.3f}" for v in params.values()) + ")"
