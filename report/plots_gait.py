"""Gait figures from the evaluation walks (the paper's Fig. 4).

Phase plots: the fused pitch β against its rate β̇ (finite differences of the trace at the control
period) of one walk per parameter set. D̄_α: the running integral of the mean absolute fused-angle
deviation over the repeated walks,

    D̄(t) = ∫_0^t E[|d(τ)|] dτ,   with a ± 2σ band from the walk-to-walk spread of ∫_0^t |d| dτ,

for the scenario's plane (pitch for both shipped scenarios). Walks that fell end early; the curves run
to the shortest walk so that every point averages the same walks.
"""
from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from simreal.report.figure_io import save_figure  # noqa: E402

COLORS = {"recommended": "tab:red", "expert": "tab:blue", "zero": "0.4"}


def phase_figure(traces: dict[str, dict[int, dict[str, np.ndarray]]], plane: str, out_dir: Path,
                 on_spot_s: float = 3.0) -> Path | None:
    names = [n for n in ("recommended", "expert", "zero") if n in traces and traces[n]]
    if not names:
        return None
    fig, axes = plt.subplots(1, len(names), figsize=(4.6 * len(names), 4.2), sharex=True, sharey=True,
                             squeeze=False)
    for ax, name in zip(axes[0], names):
        walk = traces[name][min(traces[name])]
        t, angle = walk["t"], walk[plane]
        rate = np.gradient(angle, t) if len(t) > 2 else np.zeros_like(angle)
        forward = t >= on_spot_s
        ax.plot(angle[~forward], rate[~forward], color="0.6", lw=0.6, label="on the spot")
        ax.plot(angle[forward], rate[forward], color=COLORS.get(name, "k"), lw=0.7, label="walking forward")
        ax.set_title(f"{name} gains (one walk)")
        ax.set_xlabel(f"fused {plane} (rad)")
        ax.legend(fontsize=7, loc="upper right")
    axes[0, 0].set_ylabel(f"fused {plane} rate (rad/s)")
    return save_figure(fig, out_dir / "phase.png")


def d_bar_curves(walks: dict[int, dict[str, np.ndarray]], plane: str) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(t, mean, std) of ∫_0^t |d| dτ over the walks, cut to the shortest walk."""
    n = min(len(w["t"]) for w in walks.values())
    runs = []
    for w in walks.values():
        t, d = w["t"][:n], np.abs(w[f"dev_{plane}"][:n])
        runs.append(np.concatenate([[0.0], np.cumsum(d[1:] * np.diff(t))]))
    arr = np.array(runs)
    t0 = next(iter(walks.values()))["t"][:n]
    return t0, arr.mean(0), arr.std(0, ddof=1) if len(arr) > 1 else np.zeros(n)


def d_bar_figure(traces: dict[str, dict[int, dict[str, np.ndarray]]], plane: str, out_dir: Path,
                 on_spot_s: float = 3.0) -> Path | None:
    names = [n for n in ("recommended", "expert", "zero") if n in traces and traces[n]]
    if not names:
        return None
    fig, ax = plt.subplots(figsize=(7, 4.2))
    for name in names:
        t, m, s = d_bar_curves(traces[name], plane)
        color = COLORS.get(name, "k")
        ax.plot(t, m, color=color, label=f"{name} ({len(traces[name])} walks)")
        ax.fill_between(t, m - 2 * s, m + 2 * s, color=color, alpha=0.2)
    ax.axvline(on_spot_s, color="0.7", ls=":", lw=1)
    ax.set_xlabel("t (s)")
    ax.set_ylabel(f"D̄ = ∫ E[|d_{plane}|] dt (rad·s)")
    ax.set_title("integral of the mean absolute fused-angle deviation (± 2σ)")
    ax.legend(fontsize=8)
    return save_figure(fig, out_dir / "d_bar.png")
