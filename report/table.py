"""The report's tables as data (rows of strings and numbers), computed from the ledger and the
evaluation walks; `markdown` renders them. Counts come from the ledger itself, not from result.json, so
the table of a stopped run (no result yet) is still right."""
from __future__ import annotations

from typing import Any

from simreal.report.run_data import RunData, finite_number


def run_table(run: RunData, recommendation: dict[str, Any] | None) -> list[tuple[str, str]]:
    """(quantity, value) rows: iterations, trials and falls by fidelity, the recommendation."""
    counts, falls = run.counts(), run.falls()
    done = run.done
    if run.result_note is not None:
        stopped = f"— (not finished: {run.result_note})"
    else:
        stopped = str(run.result.get("stopped_by", "— (no result.json: the run did not finish)"))
    rows = [("study", run.study.name), ("stopped by", stopped), ("iterations (results told)", str(len(done)))]
    for fid in ("sim", "real"):
        per = counts.get(fid, {})
        states = ", ".join(f"{k} {v}" for k, v in sorted(per.items()) if k != "done")
        rows.append((f"{fid} trials done", str(per.get("done", 0)) + (f" ({states})" if states else "")))
    for fid in ("sim", "real"):
        rows.append((f"falls in {fid} trials", str(falls.get(fid, 0))))
    if run.no_cost:  # a damaged ledger: named, so that the counts above add up with the ledger's
        rows.append(("done trials without a finite cost or gains (not told)",
                     f"{len(run.no_cost)}: " + ", ".join(t.trial_id for t in run.no_cost)))
    refused = run.result.get("refused_by_check")
    if refused is not None:  # kept by the daemon only (result.json), as the robot never walked them
        rows.append(("real candidates refused by the safety check", str(len(refused))))
    n_sim, n_real = counts.get("sim", {}).get("done", 0), counts.get("real", {}).get("done", 0)
    if n_real:
        rows.append(("sim trials per real trial", f"{n_sim / n_real:.1f}"))
    timing = real_timing(run)
    if timing is not None:
        rows.append(("real trials' 100 Hz cycles late", timing))
    if recommendation is not None:
        gains = ", ".join(f"{k} = {v:.4g}" for k, v in recommendation["params"].items())
        rows.append(("recommended", gains))
        rows.append(("predicted J_real there", f"{recommendation['predicted_cost']:.4g} ± "
                                                f"{recommendation['predicted_std']:.2g}"))
        inside = recommendation.get("in_safe_set")
        if inside is not None:
            rows.append(("recommendation in the robot's safe set", "yes" if inside else
                         "no: the safe set holds no point that passes the fall gate, so these are the minimizer "
                         "over the whole box: gains the robot was not allowed to walk"))
    return rows


def real_timing(run: RunData) -> str | None:
    """Late cycles of the real trials (the robot worker records them per trial): their total, the worst
    trial, and how many trials had any; trials whose counts are no finite numbers are named apart. None when
    no real trial recorded its timing (a function task)."""
    timed = [t for t in run.done if t.fidelity == "real" and "cycles" in t.components]
    if not timed:
        return None
    # A count that is no finite number (NaN, inf, text: a damaged row) would turn every sum into nan or pick
    # the wrong worst trial: such trials are left out of the figures and named.
    readable = [_count(t.components["cycles"]) and _count(t.components.get("late_cycles", 0.0)) for t in timed]
    rows = [t.components for t, ok in zip(timed, readable) if ok]
    unread = [t.trial_id for t, ok in zip(timed, readable) if not ok]
    left_out = f"{len(unread)} trials without finite counts left out: {', '.join(unread)}" if unread else ""
    if not rows:
        return f"— ({left_out})"
    late = [float(r.get("late_cycles", 0.0)) for r in rows]
    cycles = sum(float(r["cycles"]) for r in rows)
    worst = max(range(len(rows)), key=lambda i: late[i])
    return (f"{sum(late):.0f} of {cycles:.0f} ({100 * sum(late) / max(cycles, 1):.2f} %); "
            f"{sum(v > 0 for v in late)} of {len(rows)} trials had any, the worst "
            f"{late[worst]:.0f} of {float(rows[worst]['cycles']):.0f}" + (f"; {left_out}" if left_out else ""))


def _count(value: Any) -> bool:
    """A recorded cycle count: a finite number ≥ 0."""
    return finite_number(value) and value >= 0


def _ms(block: dict[str, float]) -> str:
    return f"{block['mean']:.3f} ± {block['std']:.3f}"


def evaluation_table(evaluation: dict[str, Any]) -> list[list[str]]:
    """Header + one row per parameter set: gains, J mean ± std (95% CI), S = J − ν, falls, D̄."""
    rows = [["gains", "parameters", "J (mean ± std)", "95% CI of the mean", "J − ν (stability)", "falls",
             "D̄ (rad·s)"]]
    for name, s in evaluation["sets"].items():
        sm = s["summary"]
        params = ", ".join(f"{k} = {v:.4g}" for k, v in s["params"].items())
        rows.append([name, params, _ms(sm["cost"]), f"± {sm['cost']['ci95']:.3f}", _ms(sm["stability"]),
                     f"{sm['falls']}/{sm['n']}", _ms(sm["d_bar"])])
    return rows


def improvement_table(evaluation: dict[str, Any]) -> list[list[str]]:
    rows = [["recommended against", "improvement of J", "with the penalty removed", "beyond both 95% CIs"]]
    for name, imp in evaluation["improvement"].items():
        rows.append([name, f"{imp['cost']:.1f} %", f"{imp['stability']:.1f} %", "yes" if imp["significant"] else "no"])
    return rows


def prediction_check(recommendation: dict[str, Any], evaluation: dict[str, Any]) -> str:
    """μ_real ± σ_real at the recommendation against the mean J of its evaluation walks, as a sentence.

    The minimizer of μ_real is biased low (the winner's curse: it sits where a few noisy walks came out
    lucky), so the walks, not the prediction, are the measure: in the experiment's MF-ES runs the walks
    came out above the prediction in 18 of 18 (README, "Reports")."""
    pred, sd = float(recommendation["predicted_cost"]), float(recommendation["predicted_std"])
    walked = evaluation["sets"]["recommended"]["summary"]["cost"]["mean"]
    diff = walked - pred
    in_sigmas = f" ({diff / sd:+.1f} σ_real)" if sd > 0 else ""
    return (f"The model predicted J_real = {pred:.2f} ± {sd:.2f} (σ_real) at the recommendation; its walks "
            f"gave {walked:.2f}, {diff:+.2f}{in_sigmas}. A minimizer of the posterior mean is optimistic: it "
            f"sits where a few noisy walks came out lucky. The walks are the measure.")
