"""The real optimum: the best gains an experiment knows, refined by a direct search on the fake robot.

A G^d grid is a poor ground truth in 4D (4⁴ points: its real arg-min walked 35.1 ± 24.5, worse than the
expert's gains) and only approximate in 2D (7 × 7: real-only ES found gains that walked 23.6 against the
grid optimum's 24.2). So, optionally, the best sets the experiment has walked are refined by bounded
Nelder–Mead on the fake robot itself:

    x* = argmin_x  J̄_R(x) = (1/R) Σ_k J_real(x; seed_k),

with the same R walk seeds at every x (common random numbers: the difference between two points is not
drowned in walk-to-walk noise, and the objective is a deterministic function that Nelder–Mead can
follow). Every evaluation is cached (OUT/refine_START.json), and Nelder–Mead is deterministic, so an
interrupted refinement resumes where it stopped.

Which gains are the optimum is decided with walks of their own (`search_ground_truth`): every set (the
grid's arg-min, each method's final gains) walks M more times on the selection seeds SELECT_SEED0 + k,
which neither the refinement nor the final walks use; the refinements start from the K best sets by all
their walks, final and selection; each refinement's result walks both seed sets too; and the best of
everything by all its walks is the ground truth. The final walks alone would choose a gain that falls
now and then as readily as one that does not (4D, 22 Dec 2026: real-only ES seed 7's gains walked 18.8
on 30 selection walks and 23.6, with 2 falls, on the final walks), and a single Nelder–Mead run on J̄_8
may stop on a local bump of its noisy objective (gains half-way from MF-ES seed 2's to its result walked
18.2 ± 0.6 in 40 walks, its result 18.7 ± 0.5 on the same seeds). The optimum's cost is then the mean of
its final walks (EVAL_SEED0 + k), the seeds of every other set's cost (report/experiment_targets.py).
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


def search_ground_truth(cfg, sets: dict[str, dict], evaluation: dict, out: Path,
                        log=print) -> tuple[dict[str, Any], dict[str, Any]]:
    """The refinements from the `cfg.refine_starts` best sets, and the choice of the ground truth.

    A set is judged by all its walks: its final walks (`evaluation`, EVAL_SEED0 + k) and `select_walks`
    more on SELECT_SEED0 + k; each refinement's result walks both too. Returns (the best refinement:
    {"params", "cost", "start", "evaluations", "start_set", "final_walks", "refinements"}, the choice:
    {"set", "params", "summary" (of all its walks), "means" (every candidate's)}). OUT/selection.json
    keeps the selection walks and the refinements' final walks."""
    from simreal.report.experiment import EVAL_SEED0, SELECT_SEED0, _summary, _write_json, walk_sets

    path = out / "selection.json"
    stored = json.loads(path.read_text()) if path.is_file() else {}
    selection, found_final = stored.get("selection_walks", {}), stored.get("refinements_final_walks", {})

    def save() -> None:
        _write_json(path, {"selection_walks": selection, "refinements_final_walks": found_final})

    def pooled(key: str, final: dict) -> dict[str, float]:
        return _summary(final[key]["walks"] + selection[key]["walks"])

    walk_sets(cfg, sets, selection, log, SELECT_SEED0, cfg.select_walks, "selection walks")
    save()
    summaries = {k: pooled(k, evaluation) for k in sets}
    starts: list[str] = []
    for key in sorted(summaries, key=lambda k: summaries[k]["mean"]):
        if len(starts) < max(1, cfg.refine_starts) and all(sets[key] != sets[k] for k in starts):
            starts.append(key)
    refinements = []
    for key in starts:
        log(f"refining the real optimum from {key} ({cfg.refine_evals} evaluations × {cfg.refine_walks} walks)")
        cache = out / f"refine_{key.replace('/', '_')}.json"
        refinements.append(refine_optimum(cfg.scenario, sets[key], cfg.refine_walks, cfg.refine_evals, cfg.jobs,
                                          cache, log) | {"start_set": key})
    found = {f"refined_from/{r['start_set']}": r["params"] for r in refinements}
    walk_sets(cfg, found, selection, log, SELECT_SEED0, cfg.select_walks, "selection walks of the refinements")
    walk_sets(cfg, found, found_final, log, EVAL_SEED0, cfg.eval_walks, "final walks of the refinements")
    save()
    for r in refinements:
        key = f"refined_from/{r['start_set']}"
        r["walked"] = pooled(key, found_final)
    best = dict(min(refinements, key=lambda r: r["walked"]["mean"]))
    best["final_walks"] = found_final[f"refined_from/{best['start_set']}"]
    summaries["refined_optimum"] = best["walked"]
    truth = min(summaries, key=lambda k: summaries[k]["mean"])
    choice = {"set": truth, "params": best["params"] if truth == "refined_optimum" else sets[truth],
              "summary": summaries[truth], "means": {k: v["mean"] for k, v in summaries.items()},
              "walks": {"final_seed0": EVAL_SEED0, "selection_seed0": SELECT_SEED0, "selection": cfg.select_walks}}
    log(f"ground truth: {truth}, {summaries[truth]['mean']:.2f} ± {summaries[truth]['ci95']:.2f} in "
        f"{summaries[truth]['n']} walks")
    return best | {"refinements": refinements}, choice
