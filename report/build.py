"""Build the report of a run folder: figures (PNG, Agg), the evaluation walks and DIR/report.md.

    write_report(run_dir, walks=10, evaluate=True) -> DIR/report.md

Sections: the run table (from the ledger); the posterior of J_real (Fig. 3 style); the entropy criterion
(Fig. 2); cost per trial and the recommendation over time; for gait studies the evaluation on the fake
robot (recommended vs expert vs zero gains, ≥ 10 walks each, improvement with and without the penalty)
with phase plots and D̄ (Fig. 4). A function study gets the 1D posterior and its known optimum instead.
"""
from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from simreal.report.markdown import Document
from simreal.report.run_data import RunData, load_run


def _recommendation(run: RunData, history: list[dict]) -> dict[str, Any] | None:
    rec = run.result.get("recommendation")
    if rec:
        return rec
    if not history:
        return None
    last = history[-1]
    return {"params": dict(zip(run.names, last["x"])), "predicted_cost": last["mean"],
            "predicted_std": last["std"]}


def _function_section(doc: Document, run: RunData, rec: dict[str, Any] | None) -> None:
    from simreal.workers.function.functions import FUNCTIONS

    fn = FUNCTIONS[run.study.task["function"]]
    doc.heading("Against the known optimum")
    rows = [("f_real optimum", f"{fn.f_opt_high:.4f} at {', '.join(f'{v:.4f}' for v in fn.x_opt_high)}")]
    if rec is not None:
        x = np.array([rec["params"][n] for n in run.names])
        value = float(fn(x, "real"))
        rows.append(("f_real at the recommendation", f"{value:.4f} (regret {value - fn.f_opt_high:.4f})"))
    doc.table(rows, header=False)


def _gait_section(doc: Document, run: RunData, rec: dict[str, Any] | None, walks: int, jobs: int,
                  figures: dict[str, Path | None]) -> dict | None:
    from simreal.report.evaluation import evaluate_sets, load_traces
    from simreal.report.plots_gait import d_bar_figure, phase_figure
    from simreal.report.table import evaluation_table, improvement_table, prediction_check
    from simreal.workers.sim.worker import scenario_for_task

    from simreal.broker.worker_loop import TrialFailed
    from simreal.report.run_data import RunError

    try:
        scenario = scenario_for_task(run.study.task)
    except TrialFailed as exc:  # the study names a scenario this simreal does not know
        raise RunError(f"{run.run_dir / 'study.toml'}: {exc}") from None
    doc.heading("Evaluation on the fake robot")
    if rec is None:
        doc.text("No recommendation yet: nothing to evaluate.")
        return None
    sets = {"recommended": {n: float(rec["params"][n]) for n in scenario.names},
            "expert": dict(scenario.expert), "zero": scenario.zero()}
    evaluation = evaluate_sets(run.run_dir, scenario, sets, walks=walks, jobs=jobs)
    doc.text(f"{evaluation['walks']} walks per parameter set on the emulated robot with its default reality gap, "
             f"evaluated directly (`evaluate_direct`, the real trial's code path faster than real time), the "
             f"same seeds for every set. Stored in `evaluation.json`; a second report reuses them.")
    doc.table(evaluation_table(evaluation))
    doc.table(improvement_table(evaluation))
    doc.text(prediction_check(rec, evaluation))
    traces = load_traces(run.run_dir)
    on_spot = scenario.sequence.on_spot_s
    figures["phase"] = phase_figure(traces, scenario.plane, run.run_dir / "figures", on_spot)
    figures["d_bar"] = d_bar_figure(traces, scenario.plane, run.run_dir / "figures", on_spot)
    doc.figure(figures["phase"], f"Phase plots: fused {scenario.plane} against its rate, one walk each", run.run_dir)
    doc.figure(figures["d_bar"], "Integral of the mean absolute fused-angle deviation D̄ over the walks (± 2σ)",
               run.run_dir)
    return evaluation


def write_report(run_dir: Path | str, walks: int = 10, evaluate: bool = True, jobs: int = 2,
                 checkpoints: int = 25) -> Path:
    """Write DIR/report.md and DIR/figures/*.png; returns the report's path."""
    from simreal.report.plots_posterior import posterior_figures
    from simreal.report.plots_progress import costs_figure, entropy_figure, recommendation_figure
    from simreal.report.posterior import recommendation_history
    from simreal.report.table import run_table

    run = load_run(run_dir)
    fig_dir = run.run_dir / "figures"
    fig_dir.mkdir(exist_ok=True)
    history = recommendation_history(run, checkpoints)
    rec = _recommendation(run, history)
    if rec is not None:
        from simreal.report.posterior import in_safe_set, rebuild

        inside = in_safe_set(rebuild(run), [rec["params"][n] for n in run.names], run.study.max_fall_probability)
        rec = {**rec, "in_safe_set": inside}  # None: the study has no safe set
    figures: dict[str, Path | None] = {}
    doc = Document(f"simreal report: {run.study.name}")
    if run.study.description:
        doc.text(run.study.description)
    doc.heading("Run")
    doc.table(run_table(run, rec), header=False)
    doc.heading("Posterior of the real cost")
    posts = posterior_figures(run, fig_dir)
    figures["posterior"] = posts[0] if posts else None
    if figures["posterior"] is None:
        doc.text("No trial is done yet: no posterior to plot.")
    doc.figure(figures["posterior"], "Posterior mean and std of J_real at the middle and the end of the run, and "
               "from the real trials alone (sim trials blue, real trials red)", run.run_dir)
    doc.heading("Entropy criterion")
    figures["entropy"] = entropy_figure(run, fig_dir)
    if figures["entropy"] is None:
        doc.text("The ledger holds no trial of this study yet: no entropy plot." if not run.trials else
                 "The ledger holds no decision records (`meta`): no entropy plot.")
    doc.figure(figures["entropy"], "E[ΔH] of each decision, raw and filtered, with the stopping point", run.run_dir)
    doc.heading("Trials and the recommendation over time")
    figures["costs"] = costs_figure(run, fig_dir)
    figures["recommendation"] = recommendation_figure(run, history, fig_dir)
    if figures["costs"] is None:
        doc.text("No trial is done yet: no costs and no recommendation to plot.")
    doc.figure(figures["costs"], "Cost of every trial by fidelity (× = fell)", run.run_dir)
    walked = " (with the evaluation: what the recommendation and the expert's gains walked, at the right)"
    doc.figure(figures["recommendation"], "Predicted J_real at the recommendation after t results"
               + (walked if evaluate and run.kind != "function" else ""), run.run_dir)
    evaluation = None
    if run.kind == "function":
        _function_section(doc, run, rec)
    elif evaluate:
        evaluation = _gait_section(doc, run, rec, walks, jobs, figures)
        if evaluation is not None:  # the same figure, now with what the recommendation walked
            recommendation_figure(run, history, fig_dir, evaluation)
    else:
        doc.heading("Evaluation on the fake robot")
        doc.text("Skipped (`--no-walks`).")
    path = run.run_dir / "report.md"
    path.write_text(doc.render())
    summary = {"figures": {k: str(v.relative_to(run.run_dir)) for k, v in figures.items() if v is not None},
               "recommendation": rec, "history": history,
               "evaluation": None if evaluation is None else evaluation["improvement"]}
    (run.run_dir / "report.json").write_text(json.dumps(summary, indent=1) + "\n")
    return path
