"""`simreal experiment ankle2d|arm_ankle4d` (or `python -m simreal.report.experiment_cli`): the paper's
comparison against our simulated robot — MF-ES, ES on real trials only, greedy random search with 25 real
trials, the sim-optimal gains transferred, the real optimum on a dense grid — over several seeds.

Runs in-process with direct evaluators (no broker); grids, method runs and final walks are cached in
--out DIR, so an interrupted experiment resumes (a cached run made with other settings is an error, not
reused: each run file keeps them). Prints the targets as JSON; writes DIR/experiment.json
and DIR/experiment_*.png.
"""
from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("scenario", choices=("ankle2d", "arm_ankle4d"))
    parser.add_argument("--out", type=Path, default=None, metavar="DIR", help="default runs/experiment-SCENARIO")
    parser.add_argument("--seeds", type=int, default=3, help="seeds per method (3)")
    parser.add_argument("--grid", type=int, default=None, help="grid points per dimension (9 in 2D, 4 in 4D)")
    parser.add_argument("--grid-repeats", type=int, default=2, help="walks per grid point (2)")
    parser.add_argument("--sim-repeats", type=int, default=3, help="repeats N per MF-ES sim trial (3)")
    parser.add_argument("--max-iterations", type=int, default=80, help="MF-ES iterations, sim + real (80)")
    parser.add_argument("--min-iterations", type=int, default=20)
    parser.add_argument("--threshold", type=float, default=None,
                        help="entropy threshold of MF-ES's stopping rule (default: the study's)")
    parser.add_argument("--max-real", type=int, default=None, help="MF-ES real trials (25 in 2D, 35 in 4D)")
    parser.add_argument("--es-real-trials", type=int, default=50, help="real-only ES budget (50)")
    parser.add_argument("--random-trials", type=int, default=25, help="random search real trials (25, the paper's)")
    parser.add_argument("--walks", type=int, default=10, help="final walks per parameter set (10)")
    parser.add_argument("--jobs", type=int, default=2, help="processes (2)")
    parser.add_argument("--methods", default="mfes,es_real,random", help="comma-separated subset")
    parser.add_argument("--refine", type=int, default=0, metavar="N",
                        help="search for the real optimum: refine by N Nelder–Mead evaluations on the fake "
                             "robot from the best sets walked, and choose the best of every set by walks on "
                             "seeds of their own (0: the grid's arg-min is the ground truth)")
    parser.add_argument("--refine-walks", type=int, default=8, help="walks per refinement evaluation (8)")
    parser.add_argument("--refine-starts", type=int, default=3, metavar="K",
                        help="refinements from the K best sets by all their walks, final and selection (3)")
    parser.add_argument("--select-walks", type=int, default=30, metavar="M",
                        help="walks per set that choose the ground truth, on seeds no other step uses (30)")
    parser.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                        help="override a key of the scenario's study for MF-ES, e.g. --set safety.confidence=3 "
                             "(repeatable; MF-ES's cached runs made without it are refused: delete them, "
                             "or use a fresh --out; the baselines' are kept)")
    parser.add_argument("--reuse", type=Path, default=None, metavar="DIR",
                        help="take MF-ES's trials from DIR/runs/ (an earlier experiment with the same scenario "
                             "and sizes) for as long as the new settings ask the same ones, e.g. with a lower "
                             "entropy threshold or a larger budget; the first of each fidelity is walked "
                             "again to check")


def run(args: argparse.Namespace) -> int:
    from simreal.report.experiment import CachedResultsError, ExperimentConfig, run_experiment

    methods = tuple(m for m in args.methods.split(",") if m)
    unknown = sorted(set(methods) - {"mfes", "es_real", "random"})
    if unknown:
        print(f"error: unknown method {unknown[0]!r}: use mfes, es_real, random", file=sys.stderr)
        return 2
    for name in ("seeds", "grid_repeats", "sim_repeats", "max_iterations", "es_real_trials", "random_trials", "walks",
                 "jobs", "refine_walks", "refine_starts", "select_walks"):
        if getattr(args, name) < 1:
            print(f"error: --{name.replace('_', '-')} must be ≥ 1", file=sys.stderr)
            return 2
    if args.walks < 2:
        print("error: --walks must be ≥ 2 (a confidence interval needs two walks)", file=sys.stderr)
        return 2
    from simreal.report.experiment import load_scenario_study
    from simreal.studies import StudyError

    try:
        load_scenario_study(args.scenario, tuple(args.set))
    except (StudyError, ValueError) as exc:
        print(f"error: --set: {exc}", file=sys.stderr)
        return 2
    if args.reuse is not None and not (args.reuse / "runs").is_dir():
        print(f"error: --reuse: {args.reuse} has no runs/ folder", file=sys.stderr)
        return 2
    grid = args.grid if args.grid is not None else (9 if args.scenario == "ankle2d" else 4)
    if grid < 2:
        print("error: --grid must be ≥ 2", file=sys.stderr)
        return 2
    cfg = ExperimentConfig(scenario=args.scenario, seeds=tuple(range(args.seeds)), grid=grid,
                           grid_repeats=args.grid_repeats, sim_repeats=args.sim_repeats,
                           max_iterations=args.max_iterations,
                           min_iterations=min(args.min_iterations, args.max_iterations),
                           threshold=args.threshold, max_real=args.max_real, es_real_trials=args.es_real_trials,
                           random_trials=args.random_trials, eval_walks=args.walks,
                           jobs=args.jobs, methods=methods, overrides=tuple(args.set),
                           refine_evals=max(0, args.refine), refine_walks=args.refine_walks,
                           refine_starts=args.refine_starts, select_walks=args.select_walks,
                           reuse=str(args.reuse) if args.reuse is not None else None)
    out = args.out or Path("runs") / f"experiment-{args.scenario}"
    try:
        result = run_experiment(cfg, out, log=lambda msg: print(msg, file=sys.stderr, flush=True))
    except CachedResultsError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(json.dumps(result["targets"], indent=1))
    print(f"results: {out / 'experiment.json'}; figures: {', '.join(result['figures'])}", file=sys.stderr)
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m simreal.report.experiment_cli",
                                     description=__doc__.splitlines()[0])
    add_arguments(parser)
    return run(parser.parse_args(argv))


if __name__ == "__main__":
    sys.exit(main())
