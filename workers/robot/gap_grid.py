"""Measure the reality gap ε(x) = f_real(x) − f_sim(x) on a small grid of a scenario's parameters.

f_real is the emulated robot evaluated directly (`evaluate_direct`: the fake robot's body, gap, IMU and
attitude filter, serial plant, no pty, faster than real time); f_sim is the sim worker's trial
(`run_sim_trial`, one repeat per seed). Both are averaged over the same seeds. Prints JSON: the grid,
both cost surfaces, ε, and each surface's arg-min, so one can see whether the gap moves the optimum.

    python -m simreal.workers.robot.gap_grid --scenario ankle2d --p 0,0.25,0.5,0.75,1 --d 0,0.1,0.2 --seeds 2
"""
from __future__ import annotations

import argparse
import itertools
import json
import time

import numpy as np


def measure(scenario_name: str, axes: dict[str, list[float]], seeds: list[int], jobs: int = 2) -> dict:
    from simreal.workers.gait.scenarios import get_scenario
    from simreal.workers.robot.direct import evaluate_direct
    from simreal.workers.sim.trial import SimTrialRunner

    scenario = get_scenario(scenario_name)
    names = list(axes)
    points = [dict(zip(names, values)) for values in itertools.product(*axes.values())]
    real, sim, real_falls, sim_falls = [], [], [], []
    t0 = time.perf_counter()
    with SimTrialRunner(jobs) as runner:
        for params in points:
            r = [evaluate_direct(scenario, params, seed=s, restand=5) for s in seeds]
            s_out = [runner.run(scenario, params, repeats=1, seed=s) for s in seeds]
            real.append(float(np.mean([x["cost"] for x in r])))
            sim.append(float(np.mean([x["cost"] for x in s_out])))
            real_falls.append(sum(bool(x["fell"]) for x in r))
            sim_falls.append(sum(bool(x["fell"]) for x in s_out))
    real_a, sim_a = np.array(real), np.array(sim)
    eps = real_a - sim_a
    return {
        "scenario": scenario_name, "seeds": seeds, "axes": axes, "points": points,
        "real": [round(v, 4) for v in real], "sim": [round(v, 4) for v in sim],
        "epsilon": [round(float(v), 4) for v in eps],
        "real_falls": real_falls, "sim_falls": sim_falls,
        "argmin_real": points[int(np.argmin(real_a))], "argmin_sim": points[int(np.argmin(sim_a))],
        "epsilon_mean": round(float(eps.mean()), 4), "epsilon_std": round(float(eps.std()), 4),
        "wall_seconds": round(time.perf_counter() - t0, 1),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="ankle2d")
    parser.add_argument("--p", default="0,0.25,0.5,0.75,1.0", help="values of the first parameter")
    parser.add_argument("--d", default="0,0.1,0.2", help="values of the second parameter")
    parser.add_argument("--seeds", type=int, default=2)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args(argv)
    from simreal.workers.gait.scenarios import get_scenario

    names = get_scenario(args.scenario).names
    axes = {names[0]: [float(v) for v in args.p.split(",")], names[1]: [float(v) for v in args.d.split(",")]}
    print(json.dumps(measure(args.scenario, axes, list(range(args.seeds)), args.jobs)))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
