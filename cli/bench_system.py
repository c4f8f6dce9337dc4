"""`simreal bench system`: the whole system against a sequential loop like the paper's.

For each configuration — K = 1, 2, 4 sim workers with asynchronous MF-ES, and the paper's sequential
loop (one trial at a time) — it runs `simreal run STUDY` (the fake robot at real time) in a fresh
folder and reads the ledger: wall-clock to the stopping point, iterations, trials per fidelity, the
robot's idle fraction over the run, and the sim workers' idle fraction while the robot walked.
"""
from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

from simreal.broker.ledger import read_ledger
from simreal.cli.utilization import robot_idle_fraction, sim_idle_fraction_while_robot_busy

# The study with shorter walks (3 s on the spot + 3 s forward) and a fixed split of 100 iterations, 85
# simulations and 15 real trials, so that every configuration does the same work (the asynchronous
# schedule hands the robot the iterations the sim budget leaves, see optimizer/daemon.py).
SHORT = ["task.sequence.forward_s=3", "termination.min_iterations=100", "termination.max_iterations=100",
         "budget.max_real_trials=15", "budget.max_sim_trials=85"]


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--study", default="ankle2d")
    parser.add_argument("--workers", default="1,2,4", help="sim worker counts to try (1,2,4)")
    parser.add_argument("--no-sequential", action="store_true", help="skip the sequential baseline")
    parser.add_argument("--set", action="append", default=None, metavar="KEY=VALUE",
                        help=f"study overrides (default: a shortened study: {' '.join(SHORT)})")
    parser.add_argument("--out", type=Path, default=Path("runs/bench-system"))
    parser.add_argument("--port", type=int, default=17800)
    parser.add_argument("--json", action="store_true")


def measure(run_dir: Path, wall_s: float) -> dict:
    _, trials = read_ledger(str(run_dir / "ledger.sqlite"))
    result = json.loads((run_dir / "result.json").read_text())
    starts = [a["started"] for t in trials for a in t.attempts if a.get("started")]
    ends = [a["ended"] for t in trials for a in t.attempts if a.get("ended")]
    t0, t1 = (min(starts), max(ends)) if starts and ends else (0.0, 0.0)
    done = [t for t in trials if t.state == "done"]
    return {
        "wall_s": round(wall_s, 1), "trials_span_s": round(t1 - t0, 1), "iterations": result["iterations"],
        "sim_trials": sum(t.fidelity == "sim" for t in done), "real_trials": sum(t.fidelity == "real" for t in done),
        "robot_idle_fraction": robot_idle_fraction(trials, t0, t1),
        "sim_idle_while_robot_walks": sim_idle_fraction_while_robot_busy(trials),
        "stopped_by": result["stopped_by"], "recommendation": result["recommendation"],
    }


def run(args: argparse.Namespace) -> int:
    overrides = SHORT if args.set is None else args.set
    configs = [(f"async-k{k}", k, False) for k in (int(v) for v in args.workers.split(","))]
    if not args.no_sequential:
        configs.append(("sequential-k1", 1, True))
    results = {}
    for i, (name, k, sequential) in enumerate(configs):
        run_dir = args.out / name
        if run_dir.exists():
            print(f"error: {run_dir} exists; remove it or choose another --out", file=sys.stderr)
            return 2
        argv = [sys.executable, "-m", "simreal.cli", "run", args.study, "--out", str(run_dir), "-k", str(k),
                "--port", str(args.port + i), "--no-display", "--no-report"]
        argv += [a for kv in overrides for a in ("--set", kv)] + (["--sequential"] if sequential else [])
        t = time.monotonic()
        proc = subprocess.run(argv, capture_output=True, text=True)
        if proc.returncode != 0:
            print(f"error: {name} failed:\n{proc.stdout[-2000:]}{proc.stderr[-2000:]}", file=sys.stderr)
            return 1
        results[name] = measure(run_dir, time.monotonic() - t)
        print(f"{name}: {results[name]}", file=sys.stderr)
    summary = {"study": args.study, "overrides": overrides, "results": results}
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary, indent=2 if not args.json else None))
    return 0
