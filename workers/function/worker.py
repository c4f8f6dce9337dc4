"""The function worker's `evaluate`: a two-fidelity test function (REFERENCE.md §2) as a trial.

Fidelity `sim` evaluates f_lo, `real` evaluates f_hi, at x = (x1, x2, ...) from the trial's params.
The function is the assignment's `task["function"]` if given, else the worker's own `--function`.

A synthetic fall region for tests and demos of the robot gate: with `task["fall_region"] = {name: [lo,
hi], ...}` a trial whose params lie inside that box "falls" at either fidelity: it reports `fell` and the
bounded cost `task["fall_cost"]` (default 30), as a walking trial that falls does.
"""
from __future__ import annotations

import time

import numpy as np

from simreal.broker.worker_loop import TrialContext, TrialFailed
from simreal.workers.function.functions import FUNCTIONS


def _inside(params: dict[str, float], region: dict | None) -> bool:
    if not region:
        return False
    try:
        return all(float(lo) <= params[name] <= float(hi) for name, (lo, hi) in region.items())
    except (KeyError, TypeError, ValueError) as err:
        raise TrialFailed(f"task.fall_region must map parameter names to [lo, hi]: {err}") from None


def make_evaluate(function: str, delay: float = 0.0):
    if function not in FUNCTIONS:
        raise ValueError(f"unknown function {function!r}; choose from {', '.join(sorted(FUNCTIONS))}")

    def evaluate(ctx: TrialContext) -> dict:
        name = ctx.task.get("function", function)
        f = FUNCTIONS.get(name)
        if f is None:
            raise TrialFailed(f"unknown function {name!r} in the study's task")
        missing = [p for p in f.param_names if p not in ctx.params]
        if missing:
            raise TrialFailed(f"{name} needs params {', '.join(f.param_names)}; missing {', '.join(missing)}")
        if delay > 0:
            end = time.monotonic() + delay
            while (left := end - time.monotonic()) > 0:
                if ctx.cancelled.wait(min(left, 0.1)):
                    break
                ctx.progress(1.0 - left / delay)
        x = np.array([ctx.params[p] for p in f.param_names])
        if _inside(ctx.params, ctx.task.get("fall_region")):
            fall_cost = float(ctx.task.get("fall_cost", 30.0))
            return {"cost": fall_cost, "costs": [fall_cost] * ctx.repeats, "fell": True, "components": {}}
        costs = [float(f(x, ctx.fidelity))] * ctx.repeats  # deterministic: every repeat is the same
        return {"cost": float(np.mean(costs)), "costs": costs, "fell": False, "components": {"f": costs[0]}}

    return evaluate
