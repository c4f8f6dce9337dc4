"""Posterior figures (the paper's Fig. 3): mean and std of J_real over the parameter space.

Columns: the posterior after half of the run's results, after all of them, and from the real trials
alone (what the robot's own data would say without the simulation). Sim trials blue, real trials red,
the recommendation a star. 2D: filled contours over the plane; 4D: one row per 2D slice through the
recommendation; 1D (function studies): mean ± 2σ over x.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from simreal.report.figure_io import cost_levels, save_figure  # noqa: E402
from simreal.report.posterior import grid_slice, line, rebuild, slice_pairs, trial_points  # noqa: E402
from simreal.report.run_data import RunData  # noqa: E402

SIM_COLOR, REAL_COLOR = "tab:blue", "tab:red"


def _stages(run: RunData) -> list[tuple[str, int, tuple[str, ...]]]:
    """(title, number of done trials told, fidelities told) per column."""
    n = len(run.done)
    return [(f"iteration {max(1, n // 2)} (middle)", max(1, n // 2), ("sim", "real")),
            (f"iteration {n} (end)", n, ("sim", "real")),
            (f"real trials only ({sum(t.fidelity == 'real' for t in run.done)})", n, ("real",))]


def _scatter(ax, run: RunData, upto: int, fidelities: tuple[str, ...], i: int, j: int | None) -> None:
    told = run.done[:upto]
    for fid, color in (("sim", SIM_COLOR), ("real", REAL_COLOR)):
        if fid not in fidelities:
            continue
        pts = trial_points(told, run, fid)
        if len(pts) == 0:
            continue
        fell = np.array([t.fell for t in told if t.fidelity == fid])
        y = pts[:, j] if j is not None else np.array([t.cost for t in told if t.fidelity == fid])
        ax.scatter(pts[~fell, i], y[~fell], s=14, c=color, edgecolors="white", linewidths=0.4,
                   label=f"{fid} ({len(pts)})", zorder=3)
        if fell.any():
            ax.scatter(pts[fell, i], y[fell], s=22, c=color, marker="x", label=f"{fid} fell", zorder=3)


def posterior_figures(run: RunData, out_dir: Path, n_grid: int = 41) -> list[Path]:
    """Write posterior_*.png; returns the files written (none when nothing is done)."""
    if not run.done:
        return []
    if len(run.names) == 1:
        return [_posterior_1d(run, out_dir)]
    return [_posterior_2d(run, out_dir, n_grid)]


def _posterior_1d(run: RunData, out_dir: Path) -> Path:
    fig, axes = plt.subplots(1, 3, figsize=(14, 4), sharey=True)
    for ax, (title, upto, fids) in zip(axes, _stages(run)):
        opt = rebuild(run, upto, fids)
        xs, m, s = line(opt)
        ax.plot(xs, m, color="purple", label="posterior mean of J_real")
        ax.fill_between(xs, m - 2 * s, m + 2 * s, color="gray", alpha=0.3, label="± 2σ")
        _scatter(ax, run, upto, fids, 0, None)
        if opt.told:
            x, mu, _ = opt.recommend(run.study.max_fall_probability)
            ax.plot([x[0]], [mu], "*", color="gold", markeredgecolor="k", markersize=14, label="recommendation")
        ax.set_title(title)
        ax.set_xlabel(run.names[0])
    axes[0].set_ylabel("J")
    axes[0].legend(fontsize=7, loc="best")
    fig.suptitle(f"{run.study.name}: posterior of the real cost")
    return save_figure(fig, out_dir / "posterior.png")


def _posterior_2d(run: RunData, out_dir: Path, n_grid: int) -> Path:
    stages = _stages(run)
    opts = [rebuild(run, upto, fids) for _, upto, fids in stages]
    # each column's own recommendation; 4D slices all pass through the end's, so there the star is that one
    recs = [opt.recommend(run.study.max_fall_probability)[0] for opt in opts]
    center = recs[1]
    pairs = slice_pairs(len(run.names))
    fig, axes = plt.subplots(2 * len(pairs), 3, figsize=(14, 4.2 * 2 * len(pairs)), squeeze=False)
    for r, (i, j) in enumerate(pairs):
        slices = [grid_slice(opt, i, j, center, n_grid) for opt in opts]
        levels = cost_levels(np.concatenate([s.mean.ravel() for s in slices]))
        smax = max(s.std.max() for s in slices)
        for c, ((title, upto, fids), sl) in enumerate(zip(stages, slices)):
            star = recs[c] if len(run.names) == 2 else center
            for k, (field, lv, cmap, what) in enumerate(
                    ((sl.mean, levels, "viridis", "mean"),
                     (sl.std, np.linspace(0, smax + 1e-9, 21), "Greys", "std"))):
                ax = axes[2 * r + k, c]
                cs = ax.contourf(sl.xs, sl.ys, field, levels=lv, cmap=cmap, extend="max" if k == 0 else "neither")
                fig.colorbar(cs, ax=ax, shrink=0.85)
                _scatter(ax, run, upto, fids, i, j)
                ax.plot([star[i]], [star[j]], "*", color="gold", markeredgecolor="k", markersize=13)
                ax.set_xlabel(run.names[i])
                ax.set_ylabel(run.names[j])
                ax.set_xlim(sl.xs[0], sl.xs[-1])
                ax.set_ylim(sl.ys[0], sl.ys[-1])
                ax.set_title(f"{what} of J_real, {title}", fontsize=9)
        axes[2 * r, 0].legend(fontsize=7, loc="upper right")
    where = (" of each column's data" if len(run.names) == 2
             else " at the end; 2D slices through it, trials projected")
    fig.suptitle(f"{run.study.name}: posterior of the real cost (sim blue, real red, ★ recommendation{where})")
    return save_figure(fig, out_dir / "posterior.png", dpi=80, rect=(0.0, 0.0, 1.0, 1.0 - 0.4 / fig.get_figheight()))
