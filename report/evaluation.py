"""The evaluation walks of the report's table: recommended vs expert vs zero gains on the fake robot.

Each parameter set walks the same N seeds (common random numbers) on the emulated robot with its default
reality gap, evaluated directly (`simreal.workers.robot.direct.evaluate_direct`: the real trial's whole
path, faster than real time). Per set: mean ± std of J, the 95% confidence interval of the mean
(Student t), falls; the improvement of the recommendation over a reference set is

    improvement = 1 − mean J_rec / mean J_ref          (in %, > 0: the recommendation is better)

and the same with the penalty removed (S = J − ν(x), the stability term alone, as in the paper's 53%).

The walks are stored in DIR/evaluation.json (and their traces, for the phase plots, in
DIR/evaluation_traces.npz) so that a second report reuses them instead of walking again; they are walked
again only when the recommendation, the scenario or the number of walks changed.
"""
from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from simreal.report.walk_pool import spawn_pool

EVAL_SEED0 = 900_000  # evaluation seeds, apart from the seeds the run's trials used
SETS = ("recommended", "expert", "zero")
TRACE_KEYS = ("t", "pitch", "roll", "dev_pitch", "dev_roll")


def _walk(job: tuple[Any, dict[str, float], int]) -> dict:
    from simreal.workers.robot.direct import evaluate_direct

    scenario, params, seed = job
    out = evaluate_direct(scenario, params, seed=seed, trace=True, restand=5)
    trace = out.pop("trace")
    out["seed"] = seed
    out["trace"] = {k: trace[k] for k in TRACE_KEYS if k in trace}
    return out


def d_bar(trace: dict[str, list[float]], plane: str = "pitch") -> float:
    """∫_0^T |d| dt of one walk (rectangle rule at the control period), the fused-angle deviation d of
    the scenario's plane; the mean over walks is the paper's D̄_α = ∫ E[|d_α|] dt."""
    t, d = np.asarray(trace["t"]), np.abs(np.asarray(trace[f"dev_{plane}"]))
    if len(t) < 2:
        return 0.0
    return float(np.sum(d[1:] * np.diff(t)))


def summarize(walks: list[dict]) -> dict[str, Any]:
    """mean, std (ddof 1), 95% CI half-width of the mean, falls; for J and for S = J − ν."""
    cost = np.array([w["cost"] for w in walks], float)
    stab = np.array([w["cost"] - w["penalty"] for w in walks], float)
    n = len(cost)
    tq = float(stats.t.ppf(0.975, n - 1)) if n > 1 else math.inf

    def block(v: np.ndarray) -> dict[str, float]:
        sd = float(v.std(ddof=1)) if n > 1 else 0.0
        return {"mean": float(v.mean()), "std": sd, "ci95": tq * sd / math.sqrt(n) if n > 1 else math.inf}

    return {"n": n, "cost": block(cost), "stability": block(stab), "falls": int(sum(bool(w["fell"]) for w in walks)),
            "d_bar": block(np.array([w["d_bar"] for w in walks], float))}


def improvement(rec: float, ref: float) -> float:
    """1 − rec/ref in %."""
    return 100.0 * (1.0 - rec / ref) if ref != 0 else math.nan


def improvements(sets: dict[str, dict]) -> dict[str, dict[str, float]]:
    """The recommendation against each other set: improvement of J and of S (penalty removed), in %."""
    rec = sets["recommended"]["summary"]
    out = {}
    for name, s in sets.items():
        if name == "recommended":
            continue
        ref = s["summary"]
        out[name] = {"cost": improvement(rec["cost"]["mean"], ref["cost"]["mean"]),
                     "stability": improvement(rec["stability"]["mean"], ref["stability"]["mean"]),
                     "significant": bool(ref["cost"]["mean"] - rec["cost"]["mean"]
                                         > rec["cost"]["ci95"] + ref["cost"]["ci95"])}
    return out


def _reusable(path: Path, scenario_name: str, param_sets: dict[str, dict], walks: int) -> dict | None:
    if not path.is_file():
        return None
    try:
        old = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError):
        return None
    # anything but the shape this module writes (a damaged or hand-edited file) is walked again, not trusted
    if not isinstance(old, dict) or old.get("scenario") != scenario_name or old.get("walks") != walks:
        return None
    sets = old.get("sets")
    for name, params in param_sets.items():
        got = sets.get(name) if isinstance(sets, dict) else None
        got = got.get("params") if isinstance(got, dict) else None
        if not isinstance(got, dict) or set(got) != set(params) or any(
                not isinstance(got[k], (int, float)) or not abs(got[k] - params[k]) <= 1e-12 for k in params):
            return None
        if not isinstance(sets[name].get("summary"), dict) or not isinstance(sets[name].get("walks"), list):
            return None
    if not isinstance(old.get("improvement"), dict):
        return None
    return old


def evaluate_sets(run_dir: Path, scenario, param_sets: dict[str, dict[str, float]], walks: int = 10,
                  jobs: int = 2, force: bool = False) -> dict[str, Any]:
    """Walk every set `walks` times (or reuse DIR/evaluation.json and its traces); returns the stored
    evaluation. Without DIR/evaluation_traces.npz (a results folder kept without it) the walks are made
    again, on the same seeds, for the phase plots: the costs come out as before."""
    path = run_dir / "evaluation.json"
    if walks < 1:
        raise ValueError(f"--walks must be ≥ 1, got {walks}")
    have_traces = _read_traces(run_dir / "evaluation_traces.npz") is not None
    old = None if force or not have_traces else _reusable(path, scenario.name, param_sets, walks)
    if old is not None:
        return old
    seeds = [EVAL_SEED0 + k for k in range(walks)]
    jobs_list = [(scenario, params, s) for params in param_sets.values() for s in seeds]
    if jobs > 1:
        with spawn_pool(min(jobs, len(jobs_list))) as pool:
            results = pool.map(_walk, jobs_list, chunksize=1)
    else:
        results = [_walk(j) for j in jobs_list]
    traces: dict[str, np.ndarray] = {}
    sets: dict[str, dict] = {}
    for k, (name, params) in enumerate(param_sets.items()):
        rows = []
        for w, out in enumerate(results[k * walks:(k + 1) * walks]):
            trace = out.pop("trace")
            out["d_bar"] = d_bar(trace, scenario.plane)
            for key, values in trace.items():
                traces[f"{name}/{w}/{key}"] = np.asarray(values, np.float32)
            rows.append({key: out[key] for key in ("seed", "cost", "stability", "penalty", "fell", "fall_reason",
                                                   "d_bar", "distance_m", "sim_seconds") if key in out})
        sets[name] = {"params": dict(params), "walks": rows, "summary": summarize(rows)}
    evaluation = {"scenario": scenario.name, "walks": walks, "seeds": seeds, "gap": "default",
                  "evaluator": "simreal.workers.robot.direct.evaluate_direct", "plane": scenario.plane,
                  "sets": sets, "improvement": improvements(sets)}
    tmp_npz = run_dir / "evaluation_traces.npz.tmp"
    with open(tmp_npz, "wb") as f:  # a file object: np.savez would append ".npz" to the temporary's name
        np.savez_compressed(f, **traces)
    tmp_npz.replace(run_dir / "evaluation_traces.npz")  # as evaluation.json: never half a file
    tmp = path.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(evaluation, indent=1) + "\n")
    tmp.replace(path)  # a crash never leaves half a file that a later report would trust
    return evaluation


def _read_traces(path: Path) -> dict[str, dict[int, dict[str, np.ndarray]]] | None:
    """{set: {walk: {key: array}}} from an evaluation_traces.npz; None when it is absent or unreadable (cut
    short: written before this module wrote it atomically, or damaged), which the walks then make again."""
    if not path.is_file():
        return None
    out: dict[str, dict[int, dict[str, np.ndarray]]] = {}
    try:
        with open(path, "rb") as f, np.load(f) as data:  # our file object: np.load leaks its own on a bad zip
            for key in data.files:
                name, walk, field = key.split("/")
                out.setdefault(name, {}).setdefault(int(walk), {})[field] = data[key].astype(float)
    except Exception:  # zipfile.BadZipFile, EOFError, ValueError (a key of another shape), OSError
        return None
    return out


def load_traces(run_dir: Path) -> dict[str, dict[int, dict[str, np.ndarray]]]:
    """{set: {walk: {key: array}}} from DIR/evaluation_traces.npz (empty when absent or unreadable)."""
    return _read_traces(run_dir / "evaluation_traces.npz") or {}
