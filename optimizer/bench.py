"""`simreal bench optimizer`: MF-ES sample efficiency (regret vs cost) and decision latency (ask() time).

Writes efficiency.json / latency.json / summary.json and PNG plots into --out and prints the summary
JSON. Runs go to a spawn pool of --workers processes, each with one BLAS thread (see threads.py).
"""
from __future__ import annotations

import argparse
import json
import os
import time
from multiprocessing import get_context
from pathlib import Path
from typing import Any

import numpy as np

from .bench_efficiency import BUDGET, METHODS, run_one, summarize

LATENCY_TARGETS = {(2, 100): 0.25, (4, 300): 1.0}


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--suite", choices=("efficiency", "latency", "all"), default="all")
    parser.add_argument("--seeds", type=int, default=10, help="seeds per function and method (>= 1)")
    parser.add_argument("--functions", default="forrester,branin", help="comma-separated test functions")
    parser.add_argument("--budget-scale", type=float, default=1.0, help="multiply the cost budgets")
    parser.add_argument("--dims", default="1,2,4", help="latency: comma-separated dimensions")
    parser.add_argument("--n-obs", default="10,30,100,300", help="latency: comma-separated numbers of observations")
    parser.add_argument("--repeats", type=int, default=5, help="latency: asks per setting (median)")
    parser.add_argument("--quick", action="store_true",
                        help="3 seeds (full budgets, so the comparison keeps its meaning) and 3 latency repeats")
    parser.add_argument("--workers", type=int, default=2, help="processes for the efficiency runs")
    parser.add_argument("--out", default="runs/bench-optimizer", help="directory for JSON and PNG results")
    parser.add_argument("--json", action="store_true", help="print only the JSON summary")


def _ints(text: str) -> list[int]:
    try:
        vals = [int(v) for v in text.split(",") if v.strip()]
    except ValueError:
        raise SystemExit(f"error: expected comma-separated integers, got {text!r}") from None
    if not vals or min(vals) < 1:
        raise SystemExit(f"error: expected positive integers, got {text!r}")
    return vals


def _init_worker() -> None:
    import signal

    from .threads import limit_blas_threads

    limit_blas_threads(1)
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # Ctrl-C is the parent's: no traceback from each process


def _run_job(job: tuple[str, str, int, float]) -> dict[str, Any]:
    return run_one(*job)


def _latency_job(job: tuple[int, int, int]) -> dict[str, Any]:
    from .bench_latency import measure

    return measure(*job)


def efficiency(functions: list[str], seeds: int, scale: float, workers: int) -> dict[str, Any]:
    jobs = [(fn, m, s, BUDGET[fn] * scale) for fn in functions for m in METHODS for s in range(seeds)]
    t0 = time.perf_counter()
    with get_context("spawn").Pool(max(1, workers), initializer=_init_worker) as pool:
        runs = pool.map(_run_job, jobs, chunksize=1)
    out = {fn: summarize(runs, fn, BUDGET[fn] * scale) for fn in functions}
    return {"functions": out, "runs": runs, "wall_s": time.perf_counter() - t0}


def latency(dims: list[int], n_obs: list[int], repeats: int) -> dict[str, Any]:
    jobs = [(d, n, repeats) for d in dims for n in n_obs]
    # one process, one BLAS thread, run alone: latency is not measured next to other benchmark runs
    with get_context("spawn").Pool(1, initializer=_init_worker) as pool:
        rows = pool.map(_latency_job, jobs, chunksize=1)
    targets = {f"{d}D@{n}": {"target_s": t, "median_s": r["median_s"], "met": r["median_s"] <= t}
               for (d, n), t in LATENCY_TARGETS.items() for r in rows if (r["dim"], r["n_obs"]) == (d, n)}
    return {"rows": rows, "targets": targets}


def _plot_efficiency(result: dict[str, Any], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    labels = {"mfes": "MF-ES (sim 1 : real 5)", "sfes": "ES, real only", "random": "greedy random search"}
    for fn, s in result["functions"].items():
        fig, ax = plt.subplots(figsize=(6, 4))
        grid = np.array(s["cost_grid"])
        for m, v in s["methods"].items():
            med = np.maximum(np.array(v["median"]), 1e-6)
            ax.plot(grid, med, label=f"{labels[m]} (n={v['seeds']})")
            ax.fill_between(grid, np.maximum(v["q25"], 1e-6), np.maximum(v["q75"], 1e-6), alpha=0.2)
        ax.set_yscale("log")
        ax.set_xlabel("cumulative cost (sim = 1, real = 5)")
        ax.set_ylabel("simple regret of recommendation")
        ax.set_title(f"{fn}: median and quartiles")
        ax.legend(fontsize=8)
        fig.tight_layout()
        path = out / f"efficiency_{fn}.png"
        fig.savefig(path, dpi=110)
        plt.close(fig)
        files.append(str(path))
    return files


def _plot_latency(result: dict[str, Any], out: Path) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 4))
    for d in sorted({r["dim"] for r in result["rows"]}):
        rows = sorted((r for r in result["rows"] if r["dim"] == d), key=lambda r: r["n_obs"])
        ax.plot([r["n_obs"] for r in rows], [r["median_s"] for r in rows], "o-", label=f"{d}D")
    for (d, n), t in LATENCY_TARGETS.items():
        ax.plot([n], [t], "kx")
    ax.set_xscale("log")
    ax.set_yscale("log")
    ax.set_xlabel("observations")
    ax.set_ylabel("median ask() time [s]")
    ax.set_title("MF-ES decision latency, 50 representers (x: targets)")
    ax.legend()
    fig.tight_layout()
    path = out / "latency.png"
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [str(path)]


def run(args: argparse.Namespace) -> int:
    if args.seeds < 1 or args.repeats < 1 or args.budget_scale <= 0 or args.workers < 1:
        raise SystemExit("error: --seeds, --repeats and --workers must be >= 1 and --budget-scale > 0")
    from simreal.workers.function.functions import FUNCTIONS

    functions = [f.strip() for f in args.functions.split(",") if f.strip()]
    unknown = [f for f in functions if f not in FUNCTIONS]
    if unknown or not functions:
        raise SystemExit(f"error: unknown functions {unknown}: expected some of {sorted(FUNCTIONS)}")
    seeds, scale, repeats = args.seeds, args.budget_scale, args.repeats
    if args.quick:
        seeds, repeats = min(seeds, 3), min(repeats, 3)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    summary: dict[str, Any] = {"blas_threads_per_process": 1, "cpu_count": os.cpu_count(), "plots": []}
    if args.suite in ("efficiency", "all"):
        eff = efficiency(functions, seeds, scale, args.workers)
        (out / "efficiency.json").write_text(json.dumps(eff, indent=1))
        summary["plots"] += _plot_efficiency(eff, out)
        summary["efficiency"] = {
            fn: {"budget": s["budget"],
                 "mfes_beats_both": s.get("mfes_beats_both"),
                 "regret_floor": s.get("regret_floor"),
                 "median_regret_at": s.get("median_regret_at"),
                 "mean_log10_regret_10_to_100pct": s.get("mean_log10_regret_10_to_100pct"),
                 **{m: {k: v[k] for k in ("seeds", "final_median", "final_q25", "final_q75",
                                          "mean_counts", "median_ask_s")}
                    for m, v in s["methods"].items()}}
            for fn, s in eff["functions"].items()}
        summary["efficiency_wall_s"] = eff["wall_s"]
    if args.suite in ("latency", "all"):
        lat = latency(_ints(args.dims), _ints(args.n_obs), repeats)
        (out / "latency.json").write_text(json.dumps(lat, indent=1))
        summary["plots"] += _plot_latency(lat, out)
        summary["latency"] = lat
    (out / "summary.json").write_text(json.dumps(summary, indent=1))
    text = json.dumps(summary, indent=None if args.json else 1)
    print(text)
    return 0
