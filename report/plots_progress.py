"""Figures of the run's course: the entropy criterion (the paper's Fig. 2), the cost of every trial by
fidelity, and the recommendation's predicted real cost over time.

Entropy: E[ΔH(x_t)] of each decision's chosen point and the filtered value
    F_t = (1 − v) E[ΔH(x_{t−1})] + v E[ΔH(x_t)],
both as the daemon recorded them with the trial request; the threshold as a line and the stopping point
(the run's last decision, with the reason it stopped) as a marker. The chosen point is the winner of the
choice between the fidelities (`stop_value`, what the criterion saw): once the sim budget is spent a
simulation may win while the robot walks, drawn hollow.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from simreal.report.figure_io import save_figure  # noqa: E402
from simreal.report.plots_posterior import REAL_COLOR, SIM_COLOR  # noqa: E402
from simreal.report.run_data import RunData  # noqa: E402


def entropy_figure(run: RunData, out_dir: Path) -> Path | None:
    """entropy.png, or None when the ledger holds no decisions (an old ledger without `meta`)."""
    decisions = run.decisions()
    if not decisions:
        return None
    it = np.arange(1, len(decisions) + 1)
    raw = np.array([d.get("stop_value", d["delta_h"]) for d in decisions], float)
    filt = np.array([np.nan if d.get("filtered") is None else d["filtered"] for d in decisions], float)
    ran = np.array([d["fidelity"] for d in decisions])
    choice = np.array([d.get("choice", d["fidelity"]) for d in decisions])
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(it, raw, color="0.6", lw=1, label="E[ΔH] of the chosen point (raw)")
    for f, color in (("sim", SIM_COLOR), ("real", REAL_COLOR)):
        ax.scatter(it[(choice == f) & (ran == f)], raw[(choice == f) & (ran == f)], s=10, c=color,
                   label=f"{f} decision", zorder=3)
    walked = (choice == "sim") & (ran == "real")
    if walked.any():
        ax.scatter(it[walked], raw[walked], s=18, facecolors="none", edgecolors=SIM_COLOR, zorder=3,
                   label="sim chosen, sim budget spent: the robot walked")
    ax.plot(it, filt, color="k", lw=1.8, label=f"filtered (v = {run.study.termination.velocity:g})")
    thr = run.study.termination.threshold
    if thr > 0:
        ax.axhline(thr, color="tab:green", ls="--", lw=1, label=f"threshold {thr:g}")
    ax.axvline(run.study.termination.min_iterations, color="0.7", ls=":", lw=1, label="minimum iterations")
    stop = run.result.get("stopped_by")
    if stop:
        ax.plot([it[-1]], [filt[-1] if np.isfinite(filt[-1]) else raw[-1]], "o", ms=10, mfc="none",
                mec="tab:orange", mew=2, label=f"stop: {stop}")
    positive = raw[raw > 0]
    if len(positive) and positive.max() / max(positive.min(), 1e-300) > 50:
        ax.set_yscale("log")
    ax.set_xlabel("decision")
    ax.set_ylabel("relative entropy E[ΔH]")
    ax.set_title(f"{run.study.name}: entropy criterion")
    ax.legend(fontsize=7)
    return save_figure(fig, out_dir / "entropy.png")


def costs_figure(run: RunData, out_dir: Path) -> Path | None:
    """costs.png: J of each done trial in finish order, by fidelity (falls marked ×)."""
    done = run.done
    if not done:
        return None
    fig, ax = plt.subplots(figsize=(8, 4))
    n = np.arange(1, len(done) + 1)
    for f, color in (("sim", SIM_COLOR), ("real", REAL_COLOR)):
        mask = np.array([t.fidelity == f for t in done])
        fell = np.array([t.fell for t in done])
        cost = np.array([t.cost for t in done], float)
        ax.scatter(n[mask & ~fell], cost[mask & ~fell], s=14, c=color, label=f"{f} ({int(mask.sum())})")
        if (mask & fell).any():
            ax.scatter(n[mask & fell], cost[mask & fell], s=26, c=color, marker="x",
                       label=f"{f} fell ({int((mask & fell).sum())})")
    ax.set_xlabel("trial (finish order)")
    ax.set_ylabel("cost J")
    ax.set_title(f"{run.study.name}: cost per trial by fidelity")
    ax.legend(fontsize=8)
    return save_figure(fig, out_dir / "costs.png")


def recommendation_figure(run: RunData, history: list[dict], out_dir: Path,
                          evaluation: dict | None = None) -> Path | None:
    """recommendation.png: predicted J_real (mean ± 2σ) at the recommendation after t results; with the
    report's `evaluation`, also what the final recommendation and the expert's gains cost in their walks
    (mean ± 95 % CI), at the right: a prediction pulled down by a few lucky walks shows as a gap there."""
    if not history:
        return None
    t = np.array([h["told"] for h in history])
    m = np.array([h["mean"] for h in history])
    s = np.array([h["std"] for h in history])
    fig, ax = plt.subplots(figsize=(8, 4))
    ax.plot(t, m, "o-", color="purple", ms=3, label="predicted J_real at the recommendation")
    ax.fill_between(t, m - 2 * s, m + 2 * s, color="purple", alpha=0.15, label="± 2σ")
    real_at = [i + 1 for i, d in enumerate(run.done) if d.fidelity == "real"]
    for k, r in enumerate(real_at):
        ax.axvline(r, color=REAL_COLOR, alpha=0.25, lw=0.8, label="real trial" if k == 0 else None)
    if evaluation is not None:
        end = t[-1] + max(2.0, 0.02 * t[-1])
        for k, (name, color) in enumerate((("recommended", "purple"), ("expert", "tab:blue"))):
            got = evaluation["sets"].get(name, {}).get("summary", {}).get("cost")
            if got:
                ax.errorbar([end + 2.0 * k], [got["mean"]], yerr=[got["ci95"]], fmt="s", color=color, capsize=3,
                            label=f"{name}: walked {got['mean']:.1f} ± {got['ci95']:.1f} "
                                  f"({evaluation['walks']} walks, 95 % CI)")
    ax.set_xlabel("trials told")
    ax.set_ylabel("J_real")
    ax.set_title(f"{run.study.name}: the recommendation's predicted real cost")
    ax.legend(fontsize=8)
    return save_figure(fig, out_dir / "recommendation.png")
