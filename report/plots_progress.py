"""Figures of the run's course: the entropy criterion (the paper's Fig. 2), the cost of every trial by
fidelity, and the recommendation's predicted real cost over time.

Entropy: E[ΔH(x_t)] of each decision's chosen point and the filtered value
    F_t = (1 − v) E[ΔH(x_{t−1})] + v E[ΔH(x_t)],
both as the daemon recorded them with the trial request; the threshold as a line and the stopping point
(the run's last decision, with the reason it stopped) as a marker. The chosen point is the winner of the
choice between the fidelities (`stop_value`, what the criterion saw): once the sim budget is spent a
simulation may win while the robot walks, drawn hollow. The sims asked only to fill a slot while the
robot walks are no such choice (the criterion does not see them) and are drawn apart, in light grey;
the real-trial floor `min_real_trials`, which holds the stop back, is drawn where its last trial was asked.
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


def entropy_series(decisions: list[dict], min_real_trials: int = 0) -> dict[str, np.ndarray | int | None]:
    """The figure's data. `free`: the decisions the criterion saw; the others (meta `free` false) filled a
    sim slot while the robot walked, were not a choice between the fidelities and carry no filtered value.
    `floor_at`: the decision that asked the real trial number `min_real_trials`, before whose result the
    criterion may not stop (None without a floor, or when the run asked fewer)."""
    raw = np.array([_value(d.get("stop_value", d["delta_h"])) for d in decisions], float)
    filt = np.array([_value(d.get("filtered")) for d in decisions], float)
    ran = np.array([d["fidelity"] for d in decisions])
    real_at = np.flatnonzero(ran == "real")
    floor_at = int(real_at[min_real_trials - 1]) + 1 if 0 < min_real_trials <= len(real_at) else None
    return {"it": np.arange(1, len(decisions) + 1), "raw": raw, "filtered": filt, "ran": ran,
            "choice": np.array([d.get("choice", d["fidelity"]) for d in decisions]),
            "free": np.array([bool(d.get("free", True)) for d in decisions]), "floor_at": floor_at}


def _value(v: object) -> float:
    """A recorded E[ΔH] as a float; nan when there is none or it is no number (a damaged meta)."""
    return float(v) if isinstance(v, (int, float)) and not isinstance(v, bool) else np.nan


def entropy_figure(run: RunData, out_dir: Path) -> Path | None:
    """entropy.png, or None when the ledger holds no decisions (an old ledger without `meta`)."""
    decisions = run.decisions()
    if not decisions:
        return None
    term = run.study.termination
    s = entropy_series(decisions, term.min_real_trials)
    it, raw, filt, ran, choice, free = s["it"], s["raw"], s["filtered"], s["ran"], s["choice"], s["free"]
    # NaN or ±inf in a decision's record: no point to draw (a line to −inf on the log axis, a scale set by inf);
    # left out of every curve and counted on the plot, so that it does not pass for the whole run
    unplotted = int((~np.isfinite(raw) | np.isinf(filt)).sum())
    free_all, free = free, free & np.isfinite(raw)
    fig, ax = plt.subplots(figsize=(10, 4))
    ax.plot(it[free], raw[free], color="0.6", lw=1, label="E[ΔH] of the chosen point (raw)")
    for f, color in (("sim", SIM_COLOR), ("real", REAL_COLOR)):
        mask = free & (choice == f) & (ran == f)
        ax.scatter(it[mask], raw[mask], s=10, c=color, label=f"{f} decision", zorder=3)
    walked = free & (choice == "sim") & (ran == "real")
    if walked.any():
        ax.scatter(it[walked], raw[walked], s=18, facecolors="none", edgecolors=SIM_COLOR, zorder=3,
                   label="sim chosen, sim budget spent: the robot walked")
    forced = ~free_all & np.isfinite(raw)
    if forced.any():
        ax.scatter(it[forced], raw[forced], s=8, c="0.8", zorder=2,
                   label="sim asked to fill a slot (not seen by the criterion)")
    seen = free_all & np.isfinite(filt)
    ax.plot(it[seen], filt[seen], color="k", lw=1.8, label=f"filtered (v = {term.velocity:g})")
    if term.threshold > 0:
        ax.axhline(term.threshold, color="tab:green", ls="--", lw=1, label=f"threshold {term.threshold:g}")
    ax.axvline(term.min_iterations, color="0.7", ls=":", lw=1, label="minimum iterations")
    if s["floor_at"] is not None:
        ax.axvline(s["floor_at"], color=REAL_COLOR, ls="-.", lw=1,
                   label=f"real trial {term.min_real_trials} asked (min_real_trials)")
    stop = run.result.get("stopped_by")
    if stop:
        y, at = (filt, seen) if seen.any() else (raw, np.isfinite(raw))
        if at.any():
            ax.plot([it[at][-1]], [y[at][-1]], "o", ms=10, mfc="none", mec="tab:orange", mew=2, label=f"stop: {stop}")
    positive = raw[np.isfinite(raw) & (raw > 0)]
    if len(positive) and positive.max() / max(positive.min(), 1e-300) > 50:
        ax.set_yscale("log")
    ax.set_xlabel("decision")
    ax.set_ylabel("relative entropy E[ΔH]")
    ax.set_title(f"{run.study.name}: entropy criterion")
    if unplotted:
        ax.text(0.01, 0.98, f"{unplotted} of {len(it)} decisions without a finite E[ΔH]: not drawn",
                transform=ax.transAxes, va="top", fontsize=8, color="tab:red")
    fig.legend(*ax.get_legend_handles_labels(), fontsize=7, loc="upper right")  # beside the curves
    return save_figure(fig, out_dir / "entropy.png", rect=(0, 0, 0.69, 1))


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
