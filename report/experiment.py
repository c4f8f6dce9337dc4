"""The paper's comparison reproduced against our simulated robot (Rodriguez et al. 2018, "Experimental
Results"): MF-ES against ES on real trials only, the greedy random search with 25 real trials, and the
sim-optimal gains transferred to the real robot, all measured against the real optimum.

For tractability everything runs in-process with direct evaluators instead of through the broker:
a sim trial is `SimTrialRunner.run` (N repeats, J_sim = mean S + ν), a real trial is one walk of the
emulated robot with its default reality gap (`evaluate_direct`, the real trial's code path faster than
real time). The optimizer loop is sequential: ask (both fidelities, real candidates limited to the fall
model's P(fall) ≤ p), evaluate, tell — the paper's loop; the broker's asynchronous version differs only
in keeping several sims in flight.

Ground truth: dense grids (G points per dimension, R walks per point) of J_sim and J_real, cached in
OUT/grid_{sim,real}.json. The real optimum is the real grid's argmin — or, with `refine_evals`, the best
of every set the experiment walked and of direct searches on the robot from the best of them, chosen by
walks on seeds of its own (report/ground_truth.py); the sim-optimal gains are the sim grid's argmin.
J_real between grid points is the linear interpolation of the real grid (used to follow a method's
recommendation over its trials: "real trials to reach the same cost"). Every final parameter set is then
walked `eval_walks` times on the same seeds; targets use those walks' means and 95% CIs.

The model (lengthscale, α, prior means, signal and noise stds), the entropy threshold, the fall-probability
limit and the costs w_i are the shipped study's (`studies/SCENARIO.toml`), so the experiment tests what
`simreal run` runs; only the iteration limit is the experiment's. When the scenario ships no study file,
the prior is set "from initial experiments" the way the paper did: μ_sim, σ_sim from the sim grid; μ_ε,
σ_ε from the real-minus-sim grid; the noise stds from the spread of the grid's repeats.
"""
from __future__ import annotations

import json
import math
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np

from simreal.report.walk_pool import spawn_pool

EVAL_SEED0 = 700_000
GRID_SEED0 = 500_000
SELECT_SEED0 = 1_100_000  # the ground truth's choice (report/ground_truth.py): no other step walks these


class CachedResultsError(ValueError):
    """Results cached in the output folder that are not this experiment's: made with other settings, or by a
    robot that walks differently now. The command line says so and what to delete (exit 2), not a traceback."""


@dataclass(frozen=True)
class ExperimentConfig:
    scenario: str = "ankle2d"
    seeds: tuple[int, ...] = (0, 1, 2)
    grid: int = 9  # points per dimension of the dense grids
    grid_repeats: int = 2  # walks per grid point
    sim_repeats: int = 3  # N per sim trial of MF-ES
    max_iterations: int = 80  # MF-ES iterations (sim + real)
    min_iterations: int = 20
    threshold: float | None = None  # the entropy threshold on the filtered E[ΔH] (default: the study's)
    max_real: int | None = None  # MF-ES real trials (default 25 in 2D, 35 in 4D)
    es_real_trials: int = 50  # real-only ES budget
    random_trials: int = 25  # the paper's random search budget
    eval_walks: int = 10
    jobs: int = 2
    methods: tuple[str, ...] = ("mfes", "es_real", "random")
    overrides: tuple[str, ...] = ()  # study keys set for this experiment, "KEY=VALUE" as `simreal run --set`
    refine_evals: int = 0  # Nelder–Mead evaluations refining the real optimum on the robot (0: the grid's)
    refine_walks: int = 8  # walks per refinement evaluation (common seeds)
    refine_starts: int = 3  # refinements, from this many of the best sets (by all their walks)
    select_walks: int = 30  # walks per set on the selection seeds that choose the ground truth
    reuse: str | None = None  # an experiment folder whose MF-ES runs are replayed as far as they agree

    def real_budget(self, dim: int) -> int:
        return self.max_real if self.max_real is not None else (25 if dim <= 2 else 35)


# ---------------------------------------------------------------------- evaluation primitives
def walks(kind: str, scenario_name: str, params: dict[str, float], seed: int, n: int) -> list[dict]:
    """n walks at params: kind "sim" (PyBullet) or "real" (emulated robot); per walk cost, penalty, fell."""
    from simreal.workers.gait.scenarios import get_scenario

    scenario = get_scenario(scenario_name)
    if kind == "sim":
        from simreal.workers.sim.trial import SimTrialRunner

        with SimTrialRunner(1) as runner:
            out = runner.run(scenario, params, repeats=n, seed=seed)
        return [{"cost": c, "penalty": out["penalty"], "fell": f} for c, f in zip(out["costs"], out["fell_repeats"])]
    from simreal.workers.robot.direct import evaluate_direct

    rows = []
    for k in range(n):
        r = evaluate_direct(scenario, params, seed=seed + k, restand=5)
        rows.append({"cost": r["cost"], "penalty": r["penalty"], "fell": r["fell"]})
    return rows


def _walks_job(job: tuple) -> list[dict]:
    return walks(*job)


def _pool_map(fn, jobs: list, processes: int) -> list:
    if processes <= 1 or len(jobs) <= 1:
        return [fn(j) for j in jobs]
    pool = spawn_pool(min(processes, len(jobs)))
    try:
        out = pool.map(fn, jobs, chunksize=1)
        pool.close()
        return out
    finally:
        pool.terminate()
        pool.join()


def _pool_each(fn, jobs: list, processes: int):
    """(job, fn(job)) as each finishes, so that a long experiment caches every result at once."""
    if processes <= 1 or len(jobs) <= 1:
        for j in jobs:
            yield j, fn(j)
        return
    pool = spawn_pool(min(processes, len(jobs)))
    try:
        for i, result in pool.imap_unordered(_indexed, [(fn, i, j) for i, j in enumerate(jobs)]):
            yield jobs[i], result
        pool.close()  # let the workers finish cleanly (terminate() would break their result pipes)
    finally:
        pool.terminate()
        pool.join()


def _indexed(item: tuple) -> tuple[int, Any]:
    fn, i, job = item
    return i, fn(job)


def _write_json(path: Path, data: Any) -> None:
    tmp = path.with_suffix(path.suffix + ".tmp")
    tmp.write_text(json.dumps(data, indent=1) + "\n")
    tmp.replace(path)


# ---------------------------------------------------------------------- dense grids
def grid_axes(bounds: list[tuple[float, float]], g: int) -> list[np.ndarray]:
    return [np.linspace(lo, hi, g) for lo, hi in bounds]


def dense_grid(kind: str, cfg: ExperimentConfig, out: Path) -> dict:
    """J on the G^d grid (mean over R walks, falls counted), cached in OUT/grid_KIND.json."""
    from simreal.workers.gait.scenarios import get_scenario

    scenario = get_scenario(cfg.scenario)
    path = out / f"grid_{kind}.json"
    from simreal.workers.robot.gap import DEFAULT_GAP

    # the cache holds only for the same scenario, grid and default gap (both still being tuned)
    key = {"scenario": cfg.scenario, "grid": cfg.grid, "repeats": cfg.grid_repeats,
           "bounds": list(scenario.bounds.values()), "scenario_repr": repr(scenario), "gap": repr(DEFAULT_GAP)}
    if path.is_file():
        old = json.loads(path.read_text())
        if old.get("key") == json.loads(json.dumps(key)):
            return old
    axes = grid_axes(list(scenario.bounds.values()), cfg.grid)
    mesh = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, len(axes))
    jobs = [(kind, cfg.scenario, dict(zip(scenario.names, map(float, x))), GRID_SEED0 + 1000 * i, cfg.grid_repeats)
            for i, x in enumerate(mesh)]
    rows = _pool_map(_walks_job, jobs, cfg.jobs)
    data = {"key": key, "names": list(scenario.names), "axes": [a.tolist() for a in axes],
            "points": mesh.tolist(), "cost": [float(np.mean([w["cost"] for w in r])) for r in rows],
            "walk_std": [float(np.std([w["cost"] for w in r], ddof=1)) if len(r) > 1 else 0.0 for r in rows],
            "falls": [int(sum(w["fell"] for w in r)) for r in rows]}
    i = int(np.argmin(data["cost"]))
    data["argmin"] = {"params": dict(zip(scenario.names, mesh[i].tolist())), "cost": data["cost"][i]}
    _write_json(path, data)
    return data


def interpolator(grid: dict):
    """J(x) by linear interpolation of a dense grid (x in original units, shape (..., d))."""
    from scipy.interpolate import RegularGridInterpolator

    axes = [np.asarray(a) for a in grid["axes"]]
    values = np.asarray(grid["cost"]).reshape([len(a) for a in axes])
    f = RegularGridInterpolator(axes, values, bounds_error=False, fill_value=None)
    return lambda x: f(np.atleast_2d(np.asarray(x, float)))


def prior_from_grids(sim: dict, real: dict, sim_repeats: int) -> dict[str, float]:
    """Model settings "from initial experiments": the grids' means, spreads and repeat noise."""
    js, jr = np.asarray(sim["cost"]), np.asarray(real["cost"])
    eps = jr - js
    # pooled walk-to-walk spread (falls included: they are the noise a trial sees), a trial of N repeats
    noise_sim = math.sqrt(float(np.mean(np.square(sim["walk_std"])))) / math.sqrt(sim_repeats)
    noise_real = math.sqrt(float(np.mean(np.square(real["walk_std"]))))
    return {"mean_sim": float(js.mean()), "sigma_sim": float(max(js.std(), 1e-3)),
            "mean_error": float(eps.mean()), "sigma_error": float(max(eps.std(), 1e-3)),
            "noise_sim": max(noise_sim, 1e-3),
            "noise_error": float(max(math.sqrt(max(noise_real**2 - noise_sim**2, 0.0)), 1e-3))}


# ---------------------------------------------------------------------- one method, one seed
def load_scenario_study(scenario: str, overrides: tuple[str, ...] = ()):
    """The shipped study of the scenario with `--set` style "KEY=VALUE" overrides (StudyError if bad)."""
    from simreal.studies import load_study, parse_override

    return load_study(scenario, dict(parse_override(o) for o in overrides) or None)


def model_settings(cfg: ExperimentConfig, sim: dict, real: dict) -> dict[str, Any]:
    """The optimizer's settings: the shipped study's, else a prior from the grids (see the module doc)."""
    from simreal.optimizer.daemon import model_options, safety_options
    from simreal.studies import StudyError

    try:
        study = load_scenario_study(cfg.scenario, cfg.overrides)
    except StudyError:
        if cfg.overrides:
            raise
        model = {"lengthscale_fraction": 0.125, "alpha": 0.25, **prior_from_grids(sim, real, cfg.sim_repeats)}
        return {"model": model, "threshold": 1e-3 if cfg.threshold is None else cfg.threshold,
                "max_fall_probability": 0.2, "costs": {"sim": 10.0, "real": 50.0}, "source": "grids"}
    return {"model": model_options(study),
            "threshold": study.termination.threshold if cfg.threshold is None else cfg.threshold,
            "velocity": study.termination.velocity,
            "min_real_trials": study.termination.min_real_trials,
            "max_fall_probability": study.max_fall_probability, "safety": safety_options(study),
            "max_sim_trials": study.budget.max_sim_trials,
            "check": None if study.safety_check is None else asdict(study.safety_check),
            "costs": {"sim": study.fidelities["sim"].cost, "real": study.fidelities["real"].cost},
            "source": f"studies/{cfg.scenario}.toml" + "".join(f" --set {o}" for o in cfg.overrides)}


def _optimizer(cfg: ExperimentConfig, bounds, settings: dict, seed: int, costs: dict[str, float]):
    """MF-ES with the study's settings; its real safe set only when it has a sim fidelity (MF-ES itself:
    the paper's real-only ES baseline runs without one, with the fall gate only)."""
    from simreal.optimizer.api import MultiFidelityEntropySearch

    safety = settings.get("safety", {}) if "sim" in costs else {}
    return MultiFidelityEntropySearch(bounds, costs, seed, min_iterations=cfg.min_iterations,
                                      max_iterations=cfg.max_iterations, termination_threshold=settings["threshold"],
                                      termination_velocity=settings.get("velocity", 0.9),
                                      min_real_trials=settings.get("min_real_trials", 0), **settings["model"],
                                      **safety)


def next_fidelity(method: str, told: int, told_real: int, max_sim: int | None,
                  real_limit: int) -> tuple[bool, dict[str, Any]]:
    """(sims left, the next ask's fidelity options) after `told` trials: real-only ES always asks the
    robot; MF-ES chooses until the robot's budget is spent, then simulates, and once the sim budget is
    spent only the robot is left, the choice still made for the stopping rule (the daemon's order)."""
    sim_left = max_sim is None or told - told_real < max_sim
    if method == "es_real":
        return sim_left, {"fidelity": "real"}
    if not sim_left:
        return sim_left, {"available": ("real",)}
    return sim_left, {} if told_real < real_limit else {"fidelity": "sim"}


def recorded_trials(cfg: ExperimentConfig, method: str, seed: int) -> list[dict]:
    """The trials of `cfg.reuse`'s cached run of this method and seed ([] without one)."""
    if cfg.reuse is None:
        return []
    path = Path(cfg.reuse) / "runs" / f"{method}_{seed}.json"
    return json.loads(path.read_text())["trials"] if path.is_file() else []


def run_method(job: tuple[str, ExperimentConfig, dict, dict, int]) -> dict:
    """One method with one seed: its trials, its recommendation after each trial, its final gains.

    With `cfg.reuse`, MF-ES's trials are taken from that folder's run of the same seed for as long as the
    new run asks exactly the recorded point and fidelity: a trial's walks depend only on its index (their
    seed) and its point, so the result is the one a fresh run gives, without walking again what a
    run with another stopping rule or budget shares with it. The first reused trial of each fidelity is
    walked again to check that (a changed robot or simulator is an error, not a silent mix)."""
    from simreal.optimizer.api import NoFeasiblePoint
    from simreal.optimizer.baselines import GreedyRandomSearch
    from simreal.optimizer.daemon import MAX_REFUSALS_IN_A_ROW  # the robot stands down after these, as there
    from simreal.workers.gait.scenarios import get_scenario

    method, cfg, prior, real_grid, seed = job
    scenario = get_scenario(cfg.scenario)
    names, bounds = scenario.names, list(scenario.bounds.values())
    j_real = interpolator(real_grid)
    trials: list[dict] = []
    trace: list[dict] = []
    rng_seed = 10_000 * (seed + 1)

    recorded = recorded_trials(cfg, method, seed) if method == "mfes" and not prior.get("check") else []
    checked: set[str] = set()  # fidelities whose reused walks were walked again
    reused = 0  # the first `reused` trials are the recorded run's

    def walk_trial(kind: str, x: np.ndarray) -> dict:
        params = dict(zip(names, map(float, x)))
        n = cfg.sim_repeats if kind == "sim" else 1
        rows = walks(kind, cfg.scenario, params, rng_seed + len(trials) * 10, n)
        return {"fidelity": kind, "x": [float(v) for v in x], "cost": float(np.mean([r["cost"] for r in rows])),
                "fell": any(r["fell"] for r in rows)}

    def evaluate(kind: str, x: np.ndarray) -> dict:
        nonlocal reused
        i = len(trials)
        rec = recorded[i] if i < len(recorded) and reused == i else None
        if rec is not None and rec["fidelity"] == kind and rec["x"] == [float(v) for v in x]:
            out = {k: rec[k] for k in ("fidelity", "x", "cost", "fell")}
            if kind not in checked:
                checked.add(kind)
                fresh = walk_trial(kind, x)
                if not (math.isclose(fresh["cost"], out["cost"], rel_tol=1e-9, abs_tol=1e-9)
                        and fresh["fell"] == out["fell"]):
                    raise RuntimeError(f"{cfg.reuse}: {method} seed {seed}'s trial {i} ({kind}) walks "
                                       f"{fresh['cost']:.6g} now, {out['cost']:.6g} when recorded: the robot "
                                       "or the simulator changed since, so its trials cannot be reused")
            reused += 1
        else:
            out = walk_trial(kind, x)
        trials.append(out)
        return out

    def note(x: np.ndarray, predicted: float) -> None:
        trace.append({"trials": len(trials), "real": sum(t["fidelity"] == "real" for t in trials),
                      "x": [float(v) for v in x], "predicted": float(predicted), "j_real": float(j_real(x)[0])})

    budget = cfg.real_budget(len(names))
    refused: list[dict] = []
    if method in ("mfes", "es_real"):
        w = prior["costs"]
        costs = dict(w) if method == "mfes" else {"real": w["real"]}
        opt = _optimizer(cfg, bounds, prior, seed, costs)
        real_limit = budget if method == "mfes" else cfg.es_real_trials
        max_sim = prior.get("max_sim_trials")  # the study's sim budget: then the robot's turn, as in the daemon
        check = None
        if method == "mfes" and prior.get("check"):  # the pre-trial check, as the daemon runs it
            from simreal.workers.sim.safety_check import SimSafetyCheck

            c = prior["check"]
            check = SimSafetyCheck(c["repeats"], c["max_falls"], c["sim"])
        streak = 0  # real candidates refused in a row
        while True:
            n_real = sum(t["fidelity"] == "real" for t in trials)
            sim_left, which = next_fidelity(method, len(trials), n_real, max_sim, real_limit)
            if method == "es_real" and n_real >= real_limit:
                stopped_by = "budget"
                break
            if method == "mfes":
                stopped_by = ("max_iterations" if len(trials) >= cfg.max_iterations
                              else "entropy" if opt.should_stop()
                              else "budget" if not sim_left and n_real >= real_limit else None)
                if stopped_by:
                    break
            try:
                if streak >= MAX_REFUSALS_IN_A_ROW:
                    streak = 0
                    raise NoFeasiblePoint("the safety check refused every recent real candidate")
                s = opt.ask(**which, max_fall_probability=prior["max_fall_probability"])
            except NoFeasiblePoint:
                if method == "mfes" and not sim_left:
                    stopped_by = "no safe real candidate and no simulation left"
                    break
                # MF-ES simulates instead; real-only ES has nothing else: it asks without the fall gate
                s = opt.ask(fidelity="sim") if method == "mfes" else opt.ask(fidelity="real")
            if s.fidelity == "real" and check is not None:
                params = dict(zip(names, map(float, s.x)))
                res = check.run(scenario, params, rng_seed + len(trials) * 10 + 7919 * (len(refused) + 1))
                if not res.passed:
                    opt.withdraw(s)
                    opt.tell_refused(s.x)
                    refused.append({"x": [float(v) for v in s.x], "falls": res.falls, "walks": res.walks,
                                    "trials": len(trials)})
                    streak += 1
                    continue
            streak = 0
            r = evaluate(s.fidelity, s.x)
            opt.tell(s.x, s.fidelity, r["cost"], fell=r["fell"])
            x, m, _ = opt.recommend(prior["max_fall_probability"])
            note(x, m)
        final = opt.recommend(prior["max_fall_probability"])[0]
    elif method == "random":
        stopped_by = "budget"
        rs = GreedyRandomSearch(bounds, seed)
        for _ in range(cfg.random_trials):
            x = rs.ask()
            rs.tell(x, evaluate("real", x)["cost"])
            note(rs.best_x, rs.best_y)
        final = rs.best_x
    else:
        raise ValueError(f"unknown method {method!r}")
    return {"method": method, "seed": seed, "trials": trials, "trace": trace, "stopped_by": stopped_by,
            "final": dict(zip(names, map(float, final))),
            "real_trials": sum(t["fidelity"] == "real" for t in trials),
            "sim_trials": sum(t["fidelity"] == "sim" for t in trials),
            "real_falls": sum(t["fell"] for t in trials if t["fidelity"] == "real"),
            "refused_by_check": refused, "reused_trials": reused,
            "sim_falls": sum(t["fell"] for t in trials if t["fidelity"] == "sim")}


# ---------------------------------------------------------------------- the whole experiment
def _summary(rows: list[dict]) -> dict[str, float]:
    from scipy import stats

    c = np.array([r["cost"] for r in rows])
    s = np.array([r["cost"] - r["penalty"] for r in rows])
    n = len(c)
    sd = float(c.std(ddof=1)) if n > 1 else 0.0
    return {"n": n, "mean": float(c.mean()), "std": sd,
            "ci95": float(stats.t.ppf(0.975, n - 1)) * sd / math.sqrt(n) if n > 1 else math.inf,
            "stability_mean": float(s.mean()), "falls": int(sum(r["fell"] for r in rows))}


def _final_walks(cfg: ExperimentConfig, sets: dict[str, dict], evaluation: dict, log) -> None:
    """Walk every set `eval_walks` times on the seeds EVAL_SEED0 + k (in place in `evaluation`)."""
    walk_sets(cfg, sets, evaluation, log, EVAL_SEED0, cfg.eval_walks, "final walks")


def walk_sets(cfg: ExperimentConfig, sets: dict[str, dict], store: dict, log, seed0: int, n: int,
              what: str) -> None:
    """Walk every set n times on the seeds seed0 + k (in place in `store`, {key: params, walks, summary}).

    A set whose gains did not change keeps the walks it has (the first n of them when fewer are asked
    for) and walks only the seeds it lacks."""
    kept: dict[str, list[dict]] = {}
    for k in sets:
        if k in store and store[k]["params"] == sets[k]:
            kept[k] = store[k]["walks"][:n]
    todo = [(k, len(kept.get(k, []))) for k in sets if len(kept.get(k, [])) < n]
    log(f"{what}: {len(todo)} sets to {n} walks ({sum(n - h for _, h in todo)} walks)")
    done = _pool_map(_walks_job, [("real", cfg.scenario, sets[k], seed0 + have, n - have) for k, have in todo],
                     cfg.jobs)
    for (k, _), rows in zip(todo, done):
        kept[k] = kept.get(k, []) + rows
    for k, rows in kept.items():
        store[k] = {"params": sets[k], "walks": rows, "summary": _summary(rows)}


def check_stored_walks(cfg: ExperimentConfig, sets: dict[str, dict], evaluation: dict, path: Path, log) -> None:
    """The fake robot must walk as it did when the stored final walks were made, or the figures would mix two
    robots: the expert's stored walks are walked again, every one of them, and must come out the same (to 1e-9:
    rounding may move a walk's cost in its last bits, ≤ 3e-15 of it).

    All of them, not one: a change of the robot's stand-up (19 Dec 2026) changed 3 of the 30 walks of every
    set, the same seeds in every set, and the other 27 only in their last bits."""
    stored = evaluation.get("expert")
    if not stored or stored["params"] != sets["expert"] or not stored["walks"]:
        return
    rows = stored["walks"]
    log(f"stored final walks: the expert's {len(rows)} walked again to check that the robot walks as it did")
    jobs = [("real", cfg.scenario, sets["expert"], EVAL_SEED0 + k, 1) for k in range(len(rows))]
    # a few walks are walked here: a process pool's start would cost more than it saves
    again = [r for [r] in _pool_map(_walks_job, jobs, cfg.jobs if len(rows) >= 5 else 1)]
    changed = [k for k, (old, new) in enumerate(zip(rows, again))
               if not math.isclose(old["cost"], new["cost"], rel_tol=1e-9) or old["fell"] != new["fell"]]
    if changed:
        k = changed[0]
        raise CachedResultsError(
            f"the fake robot walks differently from when {path} was made: {len(changed)} of the expert's "
            f"{len(rows)} walks changed (walk {k}: {rows[k]['cost']:.6g} then, {again[k]['cost']:.6g} now). "
            "Delete evaluation.json and grid_real.json to walk them again on this robot (the runs' trials are "
            "the old robot's: delete runs/ to make them again), or use another --out")


def run_key(cfg: ExperimentConfig, method: str) -> dict:
    """The settings a cached run of `method` was made with. MF-ES's include the study overrides (`--set`);
    the baselines' do not: a variant of the MF-ES study is compared with the same baseline runs, which are
    kept (README, "The paper's experiments")."""
    key: dict = {"scenario": cfg.scenario, "method": method}
    if method == "mfes":
        key |= {"sim_repeats": cfg.sim_repeats, "max_iterations": cfg.max_iterations,
                "min_iterations": cfg.min_iterations, "threshold": cfg.threshold, "max_real": cfg.max_real,
                "overrides": sorted(cfg.overrides)}
    elif method == "es_real":
        key |= {"trials": cfg.es_real_trials}
    elif method == "random":
        key |= {"trials": cfg.random_trials}
    return key


def cached_run(path: Path, key: dict, log=print) -> dict | None:
    """The run stored at `path`, None when there is none; an error when it was made with other settings
    (a run of another budget or threshold must not be counted as this one's). A file without a key, from
    before keys were kept, is used with a warning."""
    if not path.is_file():
        return None
    run = json.loads(path.read_text())
    stored, now = run.get("key"), json.loads(json.dumps(key))  # as stored: tuples become lists
    if stored is None:
        log(f"  {path.name}: no settings recorded (an older run); used as it is")
    elif stored != now:
        changed = ", ".join(f"{k} {stored.get(k)!r}, now {v!r}" for k, v in now.items() if stored.get(k) != v)
        raise CachedResultsError(f"{path} was made with other settings ({changed}): delete it (and its entry "
                                 "in evaluation.json) or use another --out")
    return run


def run_experiment(cfg: ExperimentConfig, out: Path, log=print) -> dict:
    """Grids, method runs (cached per method and seed in OUT/runs/), final walks, targets → OUT/experiment.json."""
    from simreal.report.experiment_targets import targets
    from simreal.workers.gait.scenarios import get_scenario

    out.mkdir(parents=True, exist_ok=True)
    (out / "runs").mkdir(exist_ok=True)
    scenario = get_scenario(cfg.scenario)
    log(f"dense grids: {cfg.grid}^{len(scenario.names)} points × {cfg.grid_repeats} walks (sim, real)")
    sim_grid, real_grid = dense_grid("sim", cfg, out), dense_grid("real", cfg, out)
    prior = model_settings(cfg, sim_grid, real_grid)
    log(f"optimizer settings ({prior['source']}): {prior}")
    jobs, runs = [], {}
    for method in cfg.methods:
        for seed in cfg.seeds:
            cached = cached_run(out / "runs" / f"{method}_{seed}.json", run_key(cfg, method), log)
            if cached is not None:
                runs[(method, seed)] = cached
            else:
                jobs.append((method, cfg, prior, real_grid, seed))
    log(f"method runs: {len(jobs)} to do, {len(runs)} cached")
    for job, result in _pool_each(run_method, jobs, cfg.jobs):
        log(f"  {job[0]} seed {job[4]}: {result['real_trials']} real, {result['sim_trials']} sim trials")
        _write_json(out / "runs" / f"{job[0]}_{job[4]}.json", result | {"key": run_key(cfg, job[0])})
        runs[(job[0], job[4])] = result
    sets = {"expert": dict(scenario.expert), "zero": scenario.zero(),
            "sim_optimal": sim_grid["argmin"]["params"], "real_optimum": real_grid["argmin"]["params"]}
    for (method, seed), r in sorted(runs.items()):
        sets[f"{method}/{seed}"] = r["final"]
    path = out / "evaluation.json"
    evaluation = json.loads(path.read_text()) if path.is_file() else {}
    check_stored_walks(cfg, sets, evaluation, path, log)
    _final_walks(cfg, sets, evaluation, log)
    refined, choice = None, None
    if cfg.refine_evals > 0:
        from simreal.report.ground_truth import search_ground_truth

        refined, choice = search_ground_truth(cfg, sets, evaluation, out, log)
        sets["refined_optimum"] = refined["params"]
        evaluation["refined_optimum"] = refined.pop("final_walks")  # walked in the search
        _final_walks(cfg, sets, evaluation, log)
    _write_json(path, evaluation)
    result = {"config": asdict(cfg), "prior": prior, "sim_grid_argmin": sim_grid["argmin"],
              "real_grid_argmin": real_grid["argmin"], "refined_optimum": refined,
              "ground_truth_choice": choice,
              "evaluation": {k: v["summary"] | {"params": v["params"]} for k, v in evaluation.items() if k in sets},
              "runs": {f"{m}/{s}": {k: r.get(k) for k in ("real_trials", "sim_trials", "real_falls", "sim_falls",
                                                          "stopped_by", "final", "refused_by_check",
                                                          "reused_trials")}
                       for (m, s), r in sorted(runs.items())}}
    result["targets"] = targets(result, runs, len(scenario.names))
    _write_json(out / "experiment.json", result)
    from simreal.report.experiment_plots import experiment_figures

    result["figures"] = [str(p.name) for p in experiment_figures(result, runs, sim_grid, real_grid, out)]
    _write_json(out / "experiment.json", result)
    return result


__all__ = ["ExperimentConfig", "run_experiment", "run_method", "dense_grid", "prior_from_grids", "walks"]
