"""`simreal bench sim`: how fast a sim trial runs, in one process and over J processes.

    simreal bench sim [--jobs J] [--repeats N] [--scenario S] [--json]

- real_time_factor: simulated seconds per wall second of whole walks (physics + controller) in one
  process, the median over `--rtf-runs` walks; `cpu_real_time_factor` the same per CPU second of this
  process (what one free core gives: on a shared machine wall time includes waiting for the CPU, see
  `load_average`); `physics_fraction` is the share of the loop's time spent in `plant.write` (the
  physics), the rest being the controller and sensor reads.
- scaling: for J = 1..`--jobs`, N repeats over a warm pool of J processes: repeats_per_s and the
  speed-up over J = 1 (the target is ≥ 0.8·J up to the core count). `repeats_per_s` and `jobs` at the
  top level are those of the largest J.
"""
from __future__ import annotations

import argparse
import json
import os
import statistics
import time


def add_arguments(parser: argparse.ArgumentParser) -> None:
    cores = os.cpu_count() or 1
    parser.add_argument("--jobs", type=int, default=cores, help=f"largest J to measure (default: {cores} cores)")
    parser.add_argument("--repeats", type=int, default=0, help="repeats per scaling trial (default 2·jobs)")
    parser.add_argument("--rtf-runs", type=int, default=3, help="walks for the single-process real-time factor")
    parser.add_argument("--scenario", default="ankle2d")
    parser.add_argument("--json", action="store_true")


def _timed_walk(scenario, params, seed: int) -> tuple[float, float, float, float]:
    """(sim seconds, wall seconds, seconds inside plant.write, CPU seconds) of one walk."""
    from simreal.workers.gait.walk import run_walk
    from simreal.workers.sim.pybullet_plant import PyBulletPlant

    with PyBulletPlant(seed=seed) as plant:
        write = plant.write
        spent = [0.0]

        def timed_write(command) -> None:
            t = time.perf_counter()
            write(command)
            spent[0] += time.perf_counter() - t

        plant.write = timed_write  # instance attribute: only this plant is timed
        t0, c0 = time.perf_counter(), time.process_time()
        result = run_walk(plant, scenario, params, seed=seed, trace=False)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
    return result.sim_seconds, wall, spent[0], cpu


def measure(jobs: int, repeats: int, rtf_runs: int, scenario_name: str) -> dict:
    from simreal.workers.gait.scenarios import get_scenario
    from simreal.workers.sim.pybullet_plant import SimConfig
    from simreal.workers.sim.trial import SimTrialRunner

    scenario = get_scenario(scenario_name)
    params = dict(scenario.expert)
    runs = [_timed_walk(scenario, params, seed) for seed in range(rtf_runs)]
    rtfs = [s / w for s, w, _, _ in runs]
    cpu_rtfs = [s / c for s, _, _, c in runs]
    physics = [p / w for _, w, p, _ in runs]
    scaling = []
    for j in range(1, jobs + 1):
        with SimTrialRunner(j) as runner:
            if j > 1:  # start the pool's processes (spawn + imports) outside the timing
                runner.run(scenario.with_sequence(on_spot_s=0.1, forward_s=0.0), params, repeats=j, seed=0)
            out = runner.run(scenario, params, repeats=repeats, seed=1)
        scaling.append({"jobs": j, "repeats": repeats, "wall_seconds": out["wall_seconds"],
                        "repeats_per_s": repeats / out["wall_seconds"]})
    base = scaling[0]["repeats_per_s"]
    for row in scaling:
        row["speedup"] = row["repeats_per_s"] / base
        row["efficiency"] = row["speedup"] / row["jobs"]
    sim = SimConfig()
    return {"real_time_factor": statistics.median(rtfs), "real_time_factor_runs": rtfs,
            "cpu_real_time_factor": statistics.median(cpu_rtfs),
            "physics_fraction": statistics.median(physics), "repeats_per_s": scaling[-1]["repeats_per_s"],
            "jobs": jobs, "scaling": scaling, "cores": os.cpu_count(), "walk_seconds": scenario.sequence.duration,
            "time_step": sim.time_step, "solver_iterations": sim.solver_iterations,
            "load_average": os.getloadavg()[0], "scenario": scenario.name}


def run(args: argparse.Namespace) -> int:
    if args.jobs < 1 or args.repeats < 0 or args.rtf_runs < 1:
        print("error: --jobs and --rtf-runs must be ≥ 1, --repeats ≥ 0")
        return 2
    result = measure(args.jobs, args.repeats or 2 * args.jobs, args.rtf_runs, args.scenario)
    if args.json:
        print(json.dumps(result))
    else:
        print(f"real-time factor {result['real_time_factor']:.1f} (physics {100 * result['physics_fraction']:.0f}%)")
        for row in result["scaling"]:
            print(f"J={row['jobs']}: {row['repeats_per_s']:.2f} repeats/s, speed-up {row['speedup']:.2f}")
    return 0
