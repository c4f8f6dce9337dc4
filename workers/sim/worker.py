"""The sim worker's `evaluate`: one broker assignment → one sim trial (N repeats over J processes).

The assignment's `task["scenario"]` names the scenario (`SCENARIOS`); `task` may also carry
`"sequence": {"on_spot_s": .., "forward_s": .., "forward_speed": ..}` to shorten or change the walk.
Parameter names are checked against the scenario: an unknown or missing name fails the trial with a
reason (the worker carries on, `serve` turns the exception into a failure). The study's bounds should
be the scenario's (`Scenario.bounds`): ν(x) is priced with the scenario's x_max, and a mismatch is
logged. Progress is reported after
each repeat. The pool of J processes lives as long as the worker.
"""
from __future__ import annotations

import dataclasses
import logging
from typing import Callable

from simreal.broker.worker_loop import TrialContext, TrialFailed
from simreal.workers.gait.scenarios import SCENARIOS, Scenario, get_scenario
from simreal.workers.sim.trial import SimTrialRunner

SEQUENCE_KEYS = ("on_spot_s", "forward_s", "forward_speed")
log = logging.getLogger("simreal.worker.sim")


def scenario_for_task(task: dict, default: str | None = None) -> Scenario:
    """The scenario an assignment's task names (with its optional walking-sequence changes)."""
    name = task.get("scenario", default)
    if name is None:
        raise TrialFailed(f"the study's task names no scenario; known: {', '.join(SCENARIOS)}")
    try:
        scenario = get_scenario(str(name))
    except ValueError as exc:
        raise TrialFailed(str(exc)) from None
    changes = task.get("sequence") or {}
    if not isinstance(changes, dict) or set(changes) - set(SEQUENCE_KEYS):
        raise TrialFailed(f"task 'sequence' may only set {', '.join(SEQUENCE_KEYS)}; got {changes!r}")
    if changes:
        try:
            scenario = scenario.with_sequence(**{k: float(v) for k, v in changes.items()})
        except (TypeError, ValueError) as exc:
            raise TrialFailed(f"task 'sequence': {exc}") from None
    return scenario


def make_evaluate(runner: SimTrialRunner, default_scenario: str | None = None,
                  sim_config=None) -> Callable[[TrialContext], dict]:
    def evaluate(ctx: TrialContext) -> dict:
        scenario = scenario_for_task(ctx.task or {}, default_scenario)
        try:
            params = scenario.validate(ctx.params)
        except ValueError as exc:
            raise TrialFailed(str(exc)) from None
        if ctx.bounds and {k: tuple(v) for k, v in ctx.bounds.items()} != scenario.bounds:
            # ν(x) uses the scenario's x_max; a study with other bounds still runs, but say so
            log.warning("study %s bounds %s differ from scenario %s bounds %s (ν uses the scenario's)",
                        ctx.study, ctx.bounds, scenario.name, scenario.bounds)
        ctx.progress(0.0, f"{scenario.name}: 0/{ctx.repeats} repeats")

        def progress(done: int, total: int) -> None:
            ctx.progress(done / total, f"{scenario.name}: {done}/{total} repeats")

        out = runner.run(scenario, params, repeats=max(1, int(ctx.repeats)), seed=int(ctx.seed),
                         sim_config=sim_config, progress=progress, cancelled=ctx.cancelled)
        components = dict(out["components"])
        components["repeats"] = float(out["repeats"])
        components["wall_seconds"] = float(out["wall_seconds"])
        return {"cost": out["cost"], "costs": out["costs"], "fell": out["fell"], "components": components}

    return evaluate


def with_sim_config(**changes):
    """A SimConfig with changes (for workers run with a non-default simulation)."""
    from simreal.workers.sim.pybullet_plant import SimConfig

    return dataclasses.replace(SimConfig(), **changes)
