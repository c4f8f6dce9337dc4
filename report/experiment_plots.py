"""Figures of the comparison: final real cost per method (mean ± 95% CI over the final walks, one point
per seed), convergence (the recommendation valued on the interpolated real grid against real trials),
and the dense sim and real grids with the optima and every method's final gains (2D; for more
dimensions the grids are shown as slices through the real optimum over the first two parameters)."""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from simreal.report.experiment_targets import ground_truth_key  # noqa: E402
from simreal.report.figure_io import cost_levels, save_figure  # noqa: E402

COLORS = {"mfes": "tab:red", "es_real": "tab:orange", "random": "tab:green", "expert": "tab:blue",
          "zero": "0.4", "sim_optimal": "tab:cyan", "real_optimum": "k", "refined_optimum": "0.25"}
LABELS = {"mfes": "MF-ES", "es_real": "ES, real only", "random": "random search (25 real)", "expert": "expert",
          "zero": "zero gains", "sim_optimal": "sim optimum, transferred", "real_optimum": "real optimum (grid)",
          "refined_optimum": "real optimum (refined)"}


def _costs(result: dict, out: Path) -> Path:
    ev = result["evaluation"]
    groups: dict[str, list[dict]] = {}
    for key, s in ev.items():
        groups.setdefault(key.split("/")[0], []).append(s)
    labels = dict(LABELS, random=f"random search ({result['config']['random_trials']} real)")
    order = [k for k in ("zero", "expert", "sim_optimal", "random", "es_real", "mfes", "real_optimum",
                         "refined_optimum") if k in groups]
    fig, ax = plt.subplots(figsize=(9, 4.2))
    for i, k in enumerate(order):
        rows = groups[k]
        xs = i + np.linspace(-0.15, 0.15, len(rows)) if len(rows) > 1 else np.array([float(i)])
        for x, r in zip(xs, rows):
            ax.errorbar([x], [r["mean"]], yerr=[r["ci95"]], fmt="o", color=COLORS[k], capsize=3)
            if r["falls"]:
                ax.annotate(f"{r['falls']} fell", (x, r["mean"]), fontsize=7, xytext=(4, 4), textcoords="offset points")
    truth = ground_truth_key(result)
    ax.axhline(ev[truth]["mean"] * 1.05, color="k", ls=":", lw=1,
               label=f"real optimum ({truth}) + 5%")
    ax.set_xticks(range(len(order)), [labels[k] for k in order], rotation=20, ha="right", fontsize=8)
    ax.set_ylabel("J on the fake robot (mean ± 95% CI)")
    ax.set_title(f"{result['config']['scenario']}: final gains on the real robot "
                 f"({result['config']['eval_walks']} walks each)")
    ax.legend(fontsize=8)
    return save_figure(fig, out / "experiment_costs.png")


def _convergence(result: dict, runs: dict, out: Path) -> Path:
    fig, ax = plt.subplots(figsize=(8, 4.2))
    seen = set()
    for (method, seed), r in sorted(runs.items()):
        t = [row["real"] for row in r["trace"]]
        j = [row["j_real"] for row in r["trace"]]
        ax.plot(t, j, color=COLORS[method], alpha=0.8, lw=1.2, label=None if method in seen else LABELS[method])
        seen.add(method)
    opt = result["real_grid_argmin"]["cost"]
    ax.axhline(opt, color="k", lw=1, ls="--", label="real grid minimum")
    ax.axhline(result["evaluation"]["expert"]["mean"], color=COLORS["expert"], lw=1, ls=":", label="expert gains")
    ax.set_xlabel("real trials")
    ax.set_ylabel("J_real at the recommendation (interpolated grid)")
    ax.set_title("convergence per method and seed")
    ax.legend(fontsize=8)
    return save_figure(fig, out / "experiment_convergence.png")


def _grids(result: dict, runs: dict, sim: dict, real: dict, out: Path) -> Path:
    axes = [np.asarray(a) for a in real["axes"]]
    names = real["names"]
    shape = [len(a) for a in axes]
    fig, panels = plt.subplots(1, 2, figsize=(12, 5.2))
    opt_idx = np.unravel_index(int(np.argmin(real["cost"])), shape)
    for ax, grid, title in ((panels[0], sim, "J_sim (dense grid)"),
                            (panels[1], real, "J_real, fake robot (dense grid)")):
        v = np.asarray(grid["cost"]).reshape(shape)
        if len(shape) > 2:  # slice through the real optimum
            v = v[(slice(None), slice(None)) + tuple(opt_idx[2:])]
        falls = np.asarray(grid["falls"]).reshape(shape)
        if len(shape) > 2:
            falls = falls[(slice(None), slice(None)) + tuple(opt_idx[2:])]
        cs = ax.contourf(axes[0], axes[1], v.T, levels=cost_levels(v), cmap="viridis", extend="max")
        fig.colorbar(cs, ax=ax)
        fi, fj = np.nonzero(falls)
        ax.scatter(axes[0][fi], axes[1][fj], marker="x", c="w", s=18, label="fell")
        for key, marker in (("sim_grid_argmin", "s"), ("real_grid_argmin", "*")):
            p = result[key]["params"]
            ax.plot([p[names[0]]], [p[names[1]]], marker, color="gold", mec="k", ms=12,
                    label=LABELS["sim_optimal" if key.startswith("sim") else "real_optimum"])
        refined = result.get("refined_optimum")
        if refined:
            p = refined["params"]
            ax.plot([p[names[0]]], [p[names[1]]], "P", color="gold", mec="k", ms=11, label=LABELS["refined_optimum"])
        p = result["evaluation"]["expert"]["params"]
        ax.plot([p[names[0]]], [p[names[1]]], "D", color=COLORS["expert"], mec="w", ms=8, label="expert")
        seen: set[str] = set()
        for (method, seed), r in sorted(runs.items()):
            f = r["final"]
            ax.plot([f[names[0]]], [f[names[1]]], "o", color=COLORS[method], mec="w", ms=7,
                    label=None if method in seen else f"{LABELS[method]}: recommended, per seed")
            seen.add(method)
        ax.set_xlabel(names[0])
        ax.set_ylabel(names[1])
        ax.set_title(title, fontsize=9)
    handles, labels = panels[0].get_legend_handles_labels()
    # below the maps, which stay clear; grey, so that the white "fell" crosses show
    fig.legend(handles, labels, fontsize=7, loc="lower center", ncol=4, facecolor="0.6", framealpha=1.0)
    return save_figure(fig, out / "experiment_grids.png", rect=(0.0, 0.13, 1.0, 1.0))


def experiment_figures(result: dict, runs: dict, sim: dict, real: dict, out: Path) -> list[Path]:
    return [_costs(result, out), _convergence(result, runs, out), _grids(result, runs, sim, real, out)]
