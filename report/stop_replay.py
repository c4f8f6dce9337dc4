"""Where would an MF-ES run of `simreal experiment` have stopped with another entropy threshold?

The decisions are deterministic (the optimizer's random streams are seeded by the seed and the number of
told and pending trials), so replaying a cached run — ask, check that the point is the recorded one, tell
the recorded trial — recovers E[ΔH] and its filtered value F_t at every iteration, and a run with
threshold θ is exactly the prefix of the recorded one up to the first t ≥ min_iterations with
F_t < θ and at least `min_real_trials` real trials told (`termination.should_stop`). Its recommendation
there is the one the run recorded after t trials; `--walks N` walks it on the final-walk seeds.

    python -m simreal.report.stop_replay DIR --threshold 0.03 [--min-real-trials 18] [--walks 30]

A floor on the real trials (`--min-real-trials`, default the study's) replays a run that stops later than
the recorded one only if the recorded run went on that far (e.g. one made with a lower threshold).

DIR is an experiment's output folder (its experiment.json says how the runs were made).
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

import numpy as np

from simreal.report.experiment import (EVAL_SEED0, ExperimentConfig, _optimizer, _pool_map, _summary, _walks_job,
                                       model_settings, next_fidelity)


def load_config(out: Path) -> ExperimentConfig:
    cfg = json.loads((out / "experiment.json").read_text())["config"]
    return ExperimentConfig(**{k: tuple(v) if isinstance(v, list) else v for k, v in cfg.items()})


def load_prior(out: Path, cfg: ExperimentConfig) -> dict:
    """The optimizer settings the experiment's runs had (from its grids and the study, as it made them)."""
    sim, real = (json.loads((out / f"grid_{k}.json").read_text()) for k in ("sim", "real"))
    return model_settings(cfg, sim, real)


def replay_decisions(out: Path, cfg: ExperimentConfig, prior: dict, seed: int) -> list[dict]:
    """Per recorded trial i: the replayed decision's E[ΔH] ("gain"), F_t after it ("filtered"), the real
    trials told before it, and whether the replay asked the recorded point ("reproduced")."""
    from simreal.optimizer.api import NoFeasiblePoint
    from simreal.workers.gait.scenarios import get_scenario

    scenario = get_scenario(cfg.scenario)
    run = json.loads((out / "runs" / f"mfes_{seed}.json").read_text())
    opt = _optimizer(cfg, list(scenario.bounds.values()), prior, seed, dict(prior["costs"]))
    real_limit, max_sim = cfg.real_budget(len(scenario.names)), prior.get("max_sim_trials")
    rows, n_real = [], 0
    for i, t in enumerate(run["trials"]):
        _, which = next_fidelity("mfes", i, n_real, max_sim, real_limit)
        try:
            s = opt.ask(**which, max_fall_probability=prior["max_fall_probability"])
        except NoFeasiblePoint:
            s = opt.ask(fidelity="sim")
        hit = bool(np.allclose(s.x, t["x"], atol=1e-6) and s.fidelity == t["fidelity"])
        rows.append({"i": i, "gain": float(s.gain), "filtered": float(opt.termination.filtered[-1]),
                     "real_told": n_real, "reproduced": hit})
        if not hit:
            opt.withdraw(s)  # the recorded trial is told instead: the replay stays on the run's path
        opt.tell(t["x"], t["fidelity"], t["cost"], fell=t["fell"])
        n_real += t["fidelity"] == "real"
    return rows


def stop_point(rows: list[dict], trace: list[dict], threshold: float, min_iterations: int,
               min_real_trials: int) -> int | None:
    """The number of trials after which the run would have stopped (None: not before its end)."""
    for r in rows:
        told = r["i"] + 1
        if (told >= min_iterations and r["filtered"] < threshold
                and trace[told - 1]["real"] >= min_real_trials):
            return told
    return None


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m simreal.report.stop_replay", description=__doc__.split("\n")[0])
    parser.add_argument("out", type=Path, help="an experiment's output folder")
    parser.add_argument("--threshold", type=float, required=True, help="the entropy threshold θ to replay")
    parser.add_argument("--min-real-trials", type=int, default=None, metavar="N",
                        help="the floor on real trials before the criterion may stop (default: the study's)")
    parser.add_argument("--walks", type=int, default=0, help="walk each stop's recommendation this often")
    args = parser.parse_args(argv)
    cfg = load_config(args.out)
    prior = load_prior(args.out, cfg)
    min_real = prior.get("min_real_trials", 0) if args.min_real_trials is None else args.min_real_trials
    from simreal.workers.gait.scenarios import get_scenario

    names = get_scenario(cfg.scenario).names
    result, jobs = [], []
    for seed in cfg.seeds:
        run = json.loads((args.out / "runs" / f"mfes_{seed}.json").read_text())
        rows = replay_decisions(args.out, cfg, prior, seed)
        stop = stop_point(rows, run["trace"], args.threshold, cfg.min_iterations, min_real)
        at = run["trace"][(stop or len(run["trace"])) - 1]
        falls = sum(t["fell"] for t in run["trials"][:stop] if t["fidelity"] == "real")
        result.append({"seed": seed, "reproduced": sum(r["reproduced"] for r in rows), "decisions": len(rows),
                       "stop": stop, "real_trials": at["real"], "real_falls": falls,
                       "params": dict(zip(names, at["x"])), "final_filtered": rows[-1]["filtered"]})
        print(f"seed {seed}: {result[-1]['reproduced']}/{len(rows)} decisions reproduced; stops after "
              f"{stop or len(rows)} trials, {at['real']} real, {falls} real falls", flush=True)
        if args.walks > 0:
            jobs.append(("real", cfg.scenario, result[-1]["params"], EVAL_SEED0, args.walks))
    for row, walked in zip(result, _pool_map(_walks_job, jobs, cfg.jobs) if jobs else []):
        row["walked"] = _summary(walked)
        print(f"seed {row['seed']}: walked {row['walked']['mean']:.2f} ± {row['walked']['ci95']:.2f}", flush=True)
    floor = "" if args.min_real_trials is None else f"_floor{args.min_real_trials}"
    path = args.out / f"stop_replay_{args.threshold:g}{floor}.json"
    path.write_text(json.dumps(result, indent=1))
    print(f"results: {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
