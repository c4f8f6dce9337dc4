"""The issue's targets measured on an experiment's results (each a row: what, the figure, met or not).

With J̄ the mean and c the 95% CI half-width of a set's final walks on the fake robot, and "the optimum"
the ground truth: the set the experiment's ground-truth search chose (report/ground_truth.py: the best of
every set walked and of the refined optimum, each by its final walks and as many more on seeds of their
own), or without that search the real grid's arg-min (an older experiment.json: the better of it and the
refined optimum by their final walks). J̄_opt is the mean of its final walks, on the seeds of every other
set's J̄: the walks of a seed are alike at nearby gains (at the eight best 2D sets the selection seeds'
walks came out 0.4–0.7 below their final walks), so a figure from other seeds would not compare.
- MF-ES within 5% of the real optimum:        J̄_mfes ≤ 1.05 J̄_opt
- better than expert / transferred sim optimum by more than the CIs:   J̄_ref − J̄_mfes > c_ref + c_mfes
- improvement over expert 1 − J̄_mfes/J̄_expert (aim ≥ 30%), beside the scenario's whole range
  1 − J̄_opt/J̄_zero and the most any gains could gain over expert, 1 − J̄_opt/J̄_expert
- real trials ≤ 25 (2D) / 35 (4D), and ≤ half of what real-only ES needs to reach the same cost: the
  level is MF-ES's final recommendation valued on the interpolated real grid, +2%; each method "needs" the
  real trials after which its own recommendation, valued the same way, first reached that level (ES that
  never did within its budget B needs > B, counted as B + 1). Only a run within 5% of the optimum counts.
  Beside it, the plainer comparison of everything MF-ES spent (its whole budget) with ES's need, and the
  issue's words taken literally: the same cost as MF-ES's, whatever it is (`..._at_its_own_cost`).
- no fall of the real robot during MF-ES; the random search's falls counted
- the gap matters: J̄_simopt ≥ 1.10 J̄_opt
"""
from __future__ import annotations

from typing import Any

import numpy as np

REACH_TOLERANCE = 1.02


def _better(ev: dict, a: str, b: str) -> bool:
    return ev[b]["mean"] - ev[a]["mean"] > ev[a]["ci95"] + ev[b]["ci95"]


def ground_truth_key(result: dict[str, Any]) -> str:
    """The key in result["evaluation"] of the ground truth (see the module's docstring)."""
    choice = result.get("ground_truth_choice")
    if choice:
        return choice["set"]
    ev = result["evaluation"]
    refined = ev.get("refined_optimum")
    return "refined_optimum" if refined and refined["mean"] < ev["real_optimum"]["mean"] else "real_optimum"


def es_trials_to_reach(trace: list[dict], level: float) -> int | None:
    """The number of real trials after which a run's recommendation is valued ≤ level (None: never)."""
    for row in trace:
        if row["j_real"] <= level:
            return int(row["real"])
    return None


def targets(result: dict[str, Any], runs: dict[tuple[str, int], dict], dim: int) -> dict[str, Any]:
    ev = result["evaluation"]
    truth = ground_truth_key(result)
    opt = ev[truth]
    choice = result.get("ground_truth_choice") or {}
    expert, zero, simopt = ev["expert"], ev["zero"], ev["sim_optimal"]
    budget = 25 if dim <= 2 else 35
    per_seed = []
    for (method, seed), run in sorted(runs.items()):
        if method != "mfes":
            continue
        key = f"mfes/{seed}"
        m = ev[key]
        row: dict[str, Any] = {
            "seed": seed, "cost": m["mean"], "ci95": m["ci95"],
            "within_5pct_of_optimum": m["mean"] <= 1.05 * opt["mean"],
            "gap_to_optimum_pct": 100.0 * (m["mean"] / opt["mean"] - 1.0),
            "better_than_expert_beyond_ci": _better(ev, key, "expert"),
            "better_than_sim_optimal_beyond_ci": _better(ev, key, "sim_optimal"),
            "improvement_over_expert_pct": 100.0 * (1.0 - m["mean"] / expert["mean"]),
            "improvement_over_expert_no_penalty_pct": 100.0 * (1.0 - m["stability_mean"] / expert["stability_mean"]),
            "real_trials": run["real_trials"], "sim_trials": run["sim_trials"],
            "real_trials_within_budget": run["real_trials"] <= budget, "real_falls": run["real_falls"],
        }
        es = runs.get(("es_real", seed))
        if es is not None and run["trace"]:
            level = run["trace"][-1]["j_real"] * REACH_TOLERANCE
            need = es_trials_to_reach(es["trace"], level)
            row["es_real_trials_to_same_cost"] = need
            # MF-ES's own count to that level: the real trials it had when its recommendation got there
            row["mfes_real_trials_to_same_cost"] = es_trials_to_reach(run["trace"], level)
            # ES that never got there within its budget needs more than the budget: compare with that
            need_bound = need if need is not None else es["real_trials"] + 1
            mine = row["mfes_real_trials_to_same_cost"]
            # only a recommendation that reached the optimum (within 5%) counts as having reached "the same cost"
            row["at_most_half_of_es"] = (row["within_5pct_of_optimum"] and mine is not None
                                         and mine <= 0.5 * need_bound)
            row["spent_at_most_half_of_es"] = row["within_5pct_of_optimum"] and run["real_trials"] <= 0.5 * need_bound
            row["at_most_half_of_es_at_its_own_cost"] = mine is not None and mine <= 0.5 * need_bound
        per_seed.append(row)
    random_falls = {f"random/{s}": r["real_falls"] for (m, s), r in runs.items() if m == "random"}
    out = {
        "ground_truth": truth, "ground_truth_cost": opt["mean"], "ground_truth_params": ev[truth].get("params"),
        "ground_truth_ci95": opt["ci95"],
        "ground_truth_all_walks": (choice.get("summary") or {}).get("mean"),
        "real_trial_budget": budget,
        "range_zero_to_optimum_pct": 100.0 * (1.0 - opt["mean"] / zero["mean"]),
        "most_possible_over_expert_pct": 100.0 * (1.0 - opt["mean"] / expert["mean"]),
        "sim_optimal_over_optimum_pct": 100.0 * (simopt["mean"] / opt["mean"] - 1.0),
        "gap_matters": simopt["mean"] >= 1.10 * opt["mean"],
        "random_search_falls": random_falls,
        "real_falls_by_method": falls_by_method(runs),
        "mfes": per_seed,
    }
    if per_seed:
        for k in ("cost", "gap_to_optimum_pct", "improvement_over_expert_pct", "real_trials"):
            out[f"median_{k}"] = float(np.median([r[k] for r in per_seed]))
        for k in ("within_5pct_of_optimum", "better_than_expert_beyond_ci", "better_than_sim_optimal_beyond_ci",
                  "real_trials_within_budget", "at_most_half_of_es", "spent_at_most_half_of_es",
                  "at_most_half_of_es_at_its_own_cost"):
            out[f"seeds_{k}"] = f"{sum(bool(r.get(k)) for r in per_seed)}/{len(per_seed)}"
        out["mfes_real_falls"] = int(sum(r["real_falls"] for r in per_seed))
        refused = [len(r.get("refused_by_check") or []) for (m, _), r in runs.items() if m == "mfes"]
        out["mfes_refused_by_check"] = int(sum(refused))  # real candidates the pre-trial check kept off the robot
    return out


def falls_by_method(runs: dict) -> dict[str, dict]:
    """Per method: real falls and real trials over all its seeds, and in how many seeds the robot never
    fell (the paper's claim is about one run per scenario; a seed is one such run)."""
    out: dict[str, dict] = {}
    for (method, _), r in sorted(runs.items()):
        if "real_falls" not in r:
            continue
        row = out.setdefault(method, {"falls": 0, "real_trials": 0, "seeds": 0, "seeds_without_a_fall": 0})
        row["falls"] += int(r["real_falls"])
        row["real_trials"] += int(r.get("real_trials", 0))
        row["seeds"] += 1
        row["seeds_without_a_fall"] += int(r["real_falls"] == 0)
    return out
