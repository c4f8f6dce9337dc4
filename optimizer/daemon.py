"""The optimizer daemon: asynchronous MF-ES for one study, driven over the broker.

A thin adapter in the shape of Optuna's samplers: `MultiFidelityEntropySearch` knows nothing of Zenoh,
and this module knows nothing of Gaussian processes beyond ask/tell. It holds no state that the broker's
ledger does not hold: every decision's numbers (H, ΔH, ΔH/w per fidelity, the filtered value) travel
with the trial request as `meta`, so a restarted daemon rebuilds the optimizer from the ledger and goes
on — finished trials are told again, unfinished ones become pending, nothing is submitted twice.

At every event (a result, a worker joining or leaving, a tick) the daemon

1. tells finished trials (done → tell(x, fidelity, J, fell); failed or abandoned → forget the pending point;
   a real one the operator abandoned → its gains kept out of the real asks, as a refusal, until retried)
   and takes back as pending the queued or running trials it does not hold: those an operator brought back
   with `simreal trials retry` (a failed, abandoned or interrupted trial may come back and be done after
   all) and those submitted by hand. Only its own decisions (a trial whose `meta` carries them) count
   against the budget, and only while they may still give a value: a failed one is uncounted, counted
   again when retried; a hand-submitted trial is told when done but never counted;
2. stops when the entropy criterion, the iteration limit or the budget says so, or when no real point is
   safe, no trial is in flight and the sim budget is spent (nothing could change that any more);
3. offers the free robot a trial: one ask over both fidelities, with real candidates restricted to a fall
   probability ≤ the study's threshold (the sim trials' fall model) and, when the study has one, to the
   real safe set (optimizer/safety.py: the expert's gains first, then where μ_real + βσ_real ≤ J_safe
   within a step of a real trial that stood). The robot walks only if
   ΔH_real/w_real beats ΔH_sim/w_sim — the paper's rule; otherwise the robot waits and saves wear. Once
   the study's sim budget (`budget.max_sim_trials`) is spent the robot walks the best real point, so the
   iterations left are the robot's: with parallel simulations and one slow robot the sims would
   otherwise take nearly all of `max_iterations` (ankle2d: 143 of 150 before the cap, 125 + 25 with it).
   The choice between the fidelities is still made (`ask(available=("real",))`) and is what the stopping
   rule sees. With the study's `[safety.check]`, a real suggestion first walks M times in the pessimistic
   simulation (workers/sim/safety_check.py, here in the daemon's process, ≈ 0.5 s a walk); refused, it is
   withdrawn and told as refused (`tell_refused`), and the next tick asks again — after
   MAX_REFUSALS_IN_A_ROW refusals with no result in between the robot waits as if no real point were safe.
   Refusals are kept in result.json, not in the ledger (no trial ran): a restarted daemon does not know
   them and checks whatever it asks again (with other seeds: a refused point may pass a second check).
   A real trial the robot worker refused before it moved (outside the robot's own limits, which may be
   narrower than the study's bounds: workers/robot/limits.py) is failed in the ledger; it is told as
   refused too (the safe set keeps a ball around it out, so the next ask does not come back to it), and
   after MAX_REFUSALS_IN_A_ROW such refusals with no real trial done in between the robot waits as if no
   real point were safe. So it does after MAX_FAILURES_IN_A_ROW real trials failed for other reasons (the
   robot cannot stand up, its link is gone): without an operator (`--no-confirm`) it would otherwise try
   for ever; a real trial done (e.g. one the operator retried) brings it back. A restart reads these from
   the ledger. The sims likewise stand down after MAX_FAILURES_IN_A_ROW sim trials failed with none done in
   between (a simulation that fails at some gains, or whose workers cannot run the study's task, fails
   again: the same state asks the same point, and a failed trial frees its budget, so the daemon would
   submit it for ever); the study goes on with the robot alone, or ends naming why; a sim trial done (one
   the operator retried) brings them back.
4. fills every free sim slot (one per live sim worker, plus `schedule.sim_slots_extra`) with
   ask(fidelity="sim"), each conditioned on all pending trials, so parallel simulations spread out.

The entropy stopping rule (filtered E[ΔH] below a threshold) is fed only with *free* decisions — the
asks of step 3, where MF-ES chose between the fidelities as in the paper's sequential loop. A forced sim
ask of step 4 reports the best a simulation can still tell, which goes to zero once J_sim is known while
a real trial may still be informative; counting it would stop the study before the robot has explored.
Without a real fidelity every ask is free. After the sim budget the rule records the ΔH of the fidelity
the choice picked, not of the real trial walked, so that it stops where the paper's loop (and the
experiment harness, which runs it) would: when the best use of the next iteration is a simulation that
would tell little. Fed with ΔH_real alone it never stopped the main job (ΔH_real 0.05–0.15 to the 25th
real trial, while the choice had turned to simulations worth 0.014–0.034 from the 15th on; replayed on a
`simreal run` ledger, 14 Dec 2026).
"""
from __future__ import annotations

import json
import logging
import math
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from simreal.optimizer.api import MultiFidelityEntropySearch, NoFeasiblePoint, Suggestion
from simreal.optimizer.termination import EntropyTermination
from simreal.studies import Study

log = logging.getLogger("simreal.optimizer.daemon")

PENDING_STATES = ("queued", "running", "interrupted")
MAX_REFUSALS_IN_A_ROW = 10  # real candidates refused by the safety check before the robot stands down
MAX_FAILURES_IN_A_ROW = 5  # real (not refused) or sim trials failed with none done in between: they stand down
STUDY_STOPPED = "study stopped ("  # the reason of the daemon's own abandons (queued trials when a study ends)


def make_optimizer(study: Study, seed: int) -> MultiFidelityEntropySearch:
    """The MF-ES library configured from a study file."""
    t = study.termination
    return MultiFidelityEntropySearch(
        bounds=study.bounds_list, costs={**study.costs, "real": study.fidelities["real"].cost}, seed=seed,
        **model_options(study), termination_threshold=t.threshold, termination_velocity=t.velocity,
        min_iterations=t.min_iterations, max_iterations=t.max_iterations, min_real_trials=t.min_real_trials,
        **safety_options(study))


def model_options(study: Study) -> dict[str, Any]:
    """The study's [model] as MF-ES constructor options (also the experiment harness's: one mapping, so
    that a key set in a study or by --set reaches both)."""
    m = study.model
    return {"lengthscale_fraction": m.lengthscale_fraction, "alpha": m.alpha, "sigma_sim": m.sigma_sim,
            "sigma_error": m.sigma_error, "mean_sim": m.mean_sim, "mean_error": m.mean_error,
            "noise_sim": m.noise_sim, "noise_error": m.noise_error, "n_representers": m.representers,
            "hyperparameters": m.hyperparameters}


def safety_options(study: Study) -> dict[str, Any]:
    """The study's real safe set (optimizer/safety.py) and the recommendation's fall cost as MF-ES
    constructor options."""
    out: dict[str, Any] = {}
    if study.recommend_fall_cost is not None:
        out["recommend_fall_cost"] = study.recommend_fall_cost
    if study.safe_cost_limit is None:
        return out
    starts = [[study.safe_start[n] for n in study.param_names]] if study.safe_start else []
    out.update({"safe_cost_limit": study.safe_cost_limit, "safe_confidence": study.safe_confidence,
                "safe_starts": starts, "safe_step": study.safe_step})
    if study.safe_anchor_margin is not None:
        out["safe_anchor_margin"] = study.safe_anchor_margin
    if study.safety_check is not None:
        out["refused_fall_evidence"] = study.safety_check.fall_evidence
    return out


def _shown(value: Any) -> str:
    return "(unset)" if not isinstance(value, (str, int, float, bool, list, dict, type(None))) else json.dumps(value)


def _key_order(*settings: dict[str, Any]) -> Callable[[str], tuple[int, int]]:
    """Keys in the study's own order (model, termination, budget, safety ...), a dropped one where it was."""
    order: dict[str, tuple[int, int]] = {}
    for rank, table in enumerate(settings):
        for k, key in enumerate(table):
            order.setdefault(key, (rank, k))
    return lambda key: order[key]


def _ours(record: Any) -> bool:
    """Is the trial a decision of this study's daemon (its numbers in `meta`), not one submitted by hand?"""
    return "delta_h" in (getattr(record, "meta", None) or {})


@dataclass
class Snapshot:
    """What the live display and the result file show; built by the daemon after every event."""

    study: str
    counts: dict[str, dict[str, int]]
    workers: list[dict[str, Any]]
    told: int
    falls: dict[str, int]
    last_delta_h: float | None
    filtered: float | None
    threshold: float
    max_iterations: int
    recommendation: dict[str, Any] | None
    elapsed_s: float  # this daemon process's
    remaining_s: float | None
    stopped_by: str | None = None
    robot_waiting: str | None = None  # why the robot is idle, when it is
    # a resumed study's wall time since its first trial was queued (the ledger's clock); None if not resumed
    study_elapsed_s: float | None = None


@dataclass
class _Pending:
    trial_id: str
    x: np.ndarray
    fidelity: str
    ours: bool = True  # False: submitted by hand, which the daemon never abandons


@dataclass
class OptimizerDaemon:
    """Run one study to its stopping point. `client` is a `simreal.broker.client.Client`."""

    study: Study
    client: Any
    seed: int = 0
    out_dir: Path | None = None
    on_progress: Callable[[Snapshot], None] | None = None
    tick_s: float = 0.5
    sequential: bool = False  # one trial at a time, as the paper ran (for comparison)
    drain_timeout_s: float = 600.0
    opt: MultiFidelityEntropySearch = field(init=False)
    _pending: dict[str, _Pending] = field(init=False, default_factory=dict)
    _told_ids: set[str] = field(init=False, default_factory=set)  # told as done: done is final
    _counted: set[str] = field(init=False, default_factory=set)  # this daemon's trials counted in the budget
    _handled: dict[str, int | None] = field(init=False, default_factory=dict)  # trial id → finish_seq handled
    _submitted: int = field(init=False, default=0)  # decisions submitted (its trials' seeds follow it)
    _submitted_by: dict[str, int] = field(init=False, default_factory=lambda: {"sim": 0, "real": 0})
    _spent: float = field(init=False, default=0.0)
    _falls: dict[str, int] = field(init=False, default_factory=lambda: {"sim": 0, "real": 0})
    _told_times: list[float] = field(init=False, default_factory=list)
    _recommendation: dict[str, Any] | None = field(init=False, default=None)
    _started: float = field(init=False, default_factory=time.monotonic)
    _first_created: float | None = field(init=False, default=None)  # a resumed study's first trial (Unix s)
    _robot_waiting: str | None = field(init=False, default=None)
    _no_safe_real_at: int | None = field(init=False, default=None)  # told count when no real point was safe
    _interrupted: set[str] = field(init=False, default_factory=set)
    check: Any = None  # the pre-trial SimSafetyCheck; None: from the study's [safety.check], if any
    _refused: list[dict[str, Any]] = field(init=False, default_factory=list)
    _refused_streak: tuple[int, int] = field(init=False, default=(0, 0))  # (told count, refusals since)
    _robot_refusals: int = field(init=False, default=0)  # real trials the robot refused since one was done
    _robot_failures: list[str] = field(init=False, default_factory=list)  # ids of real trials failed since
    _sim_failures: list[str] = field(init=False, default_factory=list)  # ids of sim trials failed since one was done
    _stood_down: str | None = field(init=False, default=None)  # why the robot stands down, if it does
    _given_up: set[str] = field(init=False, default_factory=set)  # real trials the operator abandoned
    _robot_refused: set[str] = field(init=False, default_factory=set)  # real trials the robot worker refused
    _robot_declined: tuple | None = field(init=False, default=None)  # the state in which a sim won, no slot free
    _settings_recorded: bool = field(init=False, default=False)  # this process's settings are in a trial's meta
    settings_changes: list[str] = field(init=False, default_factory=list)  # since the ledger's last decision

    def __post_init__(self) -> None:
        self.opt = make_optimizer(self.study, self.seed)
        if self.check is None and self.study.safety_check is not None:
            from simreal.workers.sim.safety_check import SimSafetyCheck

            self.check = SimSafetyCheck.from_study(self.study)
        self._check_task: Any = dict(self.study.task)  # what the check walks: the study's scenario
        if self.check is not None and self.study.task.get("kind") == "gait":
            from simreal.workers.sim.worker import scenario_for_task

            self._check_task = scenario_for_task(self._check_task)
        t = self.study.termination
        self.stopping = EntropyTermination(t.threshold, t.velocity, t.min_iterations, t.max_iterations,
                                           t.min_real_trials)

    # ------------------------------------------------------------------ rebuild from the ledger
    def _compare_settings(self, records: list) -> None:
        """Name what the study file changed since the ledger's last decision. The broker refuses other bounds
        or another task; the rest (the model, budget, termination, safety) may change on purpose, a budget
        raised for the night, but the operator should see it: the decisions from here on use the new ones."""
        recorded = [r.meta["settings"] for r in sorted(records, key=lambda r: r.created)
                    if isinstance((getattr(r, "meta", None) or {}).get("settings"), dict)]
        if not recorded:
            return  # a new study, or a ledger from before the settings were recorded
        old, new = recorded[-1], self.study.settings()
        missing = object()
        self.settings_changes = [f"{key} {_shown(old.get(key, missing))} → {_shown(new.get(key, missing))}"
                                 for key in sorted(set(old) | set(new), key=_key_order(new, old))
                                 if old.get(key, missing) != new.get(key, missing)]
        if self.settings_changes:
            log.warning("study %s: its settings differ from those of the ledger's last decision, and the decisions "
                        "from now on use the new ones: %s", self.study.name, "; ".join(self.settings_changes))

    def rebuild(self) -> None:
        """Register the study and rebuild the optimizer from every trial the ledger holds for it: the same
        state as a daemon that had run through (told, pending, counted)."""
        self.client.create_study(self.study.name, self.study.broker_spec())
        records = self.client.trials(study=self.study.name)
        self._compare_settings(records)
        for record in sorted(records, key=lambda r: r.created):  # decisions in the order they were made
            meta = getattr(record, "meta", None) or {}
            if meta.get("free") and "delta_h" in meta:
                self.stopping.update(float(meta.get("stop_value", meta["delta_h"])))
            self._submitted += int(_ours(record))
        # Done trials first, in the order they finished, then the pending ones: `tell` drops a pending point at
        # the same location and fidelity, which would otherwise be a trial still running where a done one was
        # (the safe start walked twice), lost from the conditioning.
        for record in sorted((r for r in records if r.state == "done"), key=lambda r: r.finish_seq):
            self._handled[record.trial_id] = record.finish_seq
            self._tell(record, self._x(record.params))
        for record in sorted((r for r in records if r.state in PENDING_STATES), key=lambda r: r.created):
            if record.state == "interrupted":
                self._handled[record.trial_id] = record.finish_seq
                self._interrupted.add(record.trial_id)
                # said at every start, not only when it happened: a restarted daemon's log is where an
                # operator looks, and the robot gets no trial until someone decides
                log.warning("trial %s (%s) is interrupted: waiting for `simreal trials retry|abandon %s`",
                            record.trial_id, record.fidelity, record.trial_id)
            self._add_pending(record)
        for record in records:  # failed or abandoned: no value will come; its budget is not spent
            if record.state not in PENDING_STATES and record.state != "done":
                self._handled[record.trial_id] = record.finish_seq
        ended = sorted((r for r in records if r.state in ("done", "failed", "abandoned")), key=lambda r: r.finish_seq)
        for record in ended:  # the robot's refusals, failures and given-up gains, the sims' failures, as live
            if record.fidelity == "sim":
                if record.state != "abandoned":
                    self._sim_failures = [] if record.state == "done" else self._sim_failures + [record.trial_id]
            elif record.state == "done":
                self._robot_refusals, self._robot_failures = 0, []
            elif record.state == "abandoned":
                self._given_up_by_operator(record, self._x(record.params))
            else:
                self._robot_failed(record)
        if records:
            self._first_created = min(r.created for r in records)
            log.info("rebuilt %s from the ledger: %d told, %d pending", self.study.name, len(self.opt.told),
                     len(self._pending))

    def _x(self, params: dict[str, float]) -> np.ndarray:
        return np.array([float(params[name]) for name in self.study.param_names])

    def _count(self, trial_id: str, fidelity: str) -> None:
        """Count one of this daemon's trials against the budget (once)."""
        if trial_id not in self._counted:
            self._counted.add(trial_id)
            self._submitted_by[fidelity] += 1
            self._spent += self.study.fidelities[fidelity].cost

    def _uncount(self, trial_id: str, fidelity: str) -> None:
        """A trial that will give no value (failed, abandoned) frees its budget — if it was counted."""
        if trial_id in self._counted:
            self._counted.discard(trial_id)
            self._submitted_by[fidelity] -= 1
            self._spent -= self.study.fidelities[fidelity].cost

    def _add_pending(self, record: Any) -> None:
        """A queued, running or interrupted trial: pending in the optimizer, counted if it is ours."""
        if record.trial_id in self._pending or record.trial_id in self._told_ids:
            return
        x = self._x(record.params)
        self._take_back(record, x)
        self.opt.add_pending(x, record.fidelity)
        self._pending[record.trial_id] = _Pending(record.trial_id, x, record.fidelity, _ours(record))
        if _ours(record):
            self._count(record.trial_id, record.fidelity)

    def take_in_flight(self) -> None:
        """Take back as pending the study's queued and running trials this daemon does not hold: retried by
        an operator after failed, abandoned or interrupted (the finished feed says nothing of them until they
        finish again), or submitted by hand. Without this a retried real trial's robot slot looks free and
        the robot is given a second one. Queued before running: a trial that starts in between is seen."""
        for state in ("queued", "running"):
            for record in self.client.trials(study=self.study.name, state=state):
                self._interrupted.discard(record.trial_id)
                self._add_pending(record)

    # ------------------------------------------------------------------ results
    def _tell(self, record: Any, x: np.ndarray) -> None:
        if record.trial_id in self._told_ids:
            return
        self._take_back(record, x)
        if record.trial_id not in self._pending:
            # `tell` drops a pending point at x: let it be this trial's, not another's at the same place
            self.opt.add_pending(x, record.fidelity)
        if _ours(record):
            self._count(record.trial_id, record.fidelity)  # counted again if it came back after a retry
        self._told_ids.add(record.trial_id)
        self._pending.pop(record.trial_id, None)
        self._interrupted.discard(record.trial_id)
        self.opt.tell(x, record.fidelity, float(record.cost), fell=bool(record.fell))  # drops its pending point
        if record.fidelity == "real":
            self._robot_refusals, self._robot_failures = 0, []
        else:
            self._sim_failures = []
        self._falls[record.fidelity] += int(bool(record.fell))
        self._told_times.append(time.monotonic())
        self._recommendation = None

    def handle_finished(self, record: Any) -> None:
        """A trial of this study finished (done, failed, interrupted or abandoned). A trial may finish more
        than once (retried after failed, abandoned or interrupted); each finish is handled once, and a done
        one, which is final, is told once."""
        if record.study != self.study.name or record.trial_id in self._told_ids:
            return
        seq = getattr(record, "finish_seq", None)
        if seq is not None and self._handled.get(record.trial_id) == seq:
            return
        self._handled[record.trial_id] = seq
        x = self._x(record.params)
        if record.state == "done":
            self._tell(record, x)
        elif record.state == "interrupted":
            # A real trial stopped midway: it waits for the operator (retry or abandon) and keeps the
            # robot's slot; it is never re-run from here.
            self._interrupted.add(record.trial_id)
            self._add_pending(record)
            log.warning("trial %s interrupted: waiting for `simreal trials retry|abandon %s`", record.trial_id,
                        record.trial_id)
        else:
            self._uncount(record.trial_id, record.fidelity)
            self._interrupted.discard(record.trial_id)
            if record.trial_id in self._pending:
                del self._pending[record.trial_id]
                self.opt.forget_pending(x, record.fidelity)
            log.warning("trial %s %s: %s", record.trial_id, record.state, "; ".join(record.reasons) or "-")
            if record.fidelity == "real" and record.state == "failed":
                self._robot_failed(record)
            elif record.fidelity == "real" and record.state == "abandoned":
                self._given_up_by_operator(record, x)
            elif record.state == "failed" and record.trial_id not in self._sim_failures:
                self._sim_failures.append(record.trial_id)
                if len(self._sim_failures) == MAX_FAILURES_IN_A_ROW:
                    log.warning("%s: no more simulations until one is done (see why with `simreal trials show "
                                "%s`, then `simreal trials retry %s`)", self._sims_stood_down(), record.trial_id,
                                record.trial_id)

    def _given_up_by_operator(self, record: Any, x: np.ndarray) -> None:
        """A real trial the operator abandoned (interrupted, or before it ran): the safe set keeps its gains
        out, as a refusal without a fall label, so that the next decision does not send the robot the very
        gains the operator gave up under a new trial id. Retried, it walks them (`_take_back`)."""
        if (record.reasons or [""])[-1].startswith(STUDY_STOPPED) or record.trial_id in self._given_up:
            return  # the daemon's own abandon of a trial that never ran: nothing against those gains
        self.opt.tell_refused(x, fall_evidence=False)
        self._given_up.add(record.trial_id)
        log.warning("trial %s abandoned: the robot will not be sent these gains again (`simreal trials retry %s` "
                    "walks them)", record.trial_id, record.trial_id)

    def _take_back(self, record: Any, x: np.ndarray) -> None:
        """A real trial the operator abandoned, or the robot worker refused, that was retried: its gains are no
        longer kept out (a rebuild from the ledger, where it is queued, running or done now, keeps nothing out
        for it either)."""
        for kept_out in (self._given_up, self._robot_refused):
            if record.trial_id in kept_out:
                kept_out.discard(record.trial_id)
                self.opt.forget_refusal(x)

    def _robot_failed(self, record: Any) -> None:
        """A real trial failed. Refused by the robot worker before it moved: the safe set keeps the point
        out. Failed otherwise (a fault, the robot not upright): counted towards standing down."""
        if record.refused_by_worker:
            if record.trial_id not in self._robot_refused:  # retried and refused again: one ball, as a rebuild
                self.opt.tell_refused(self._x(record.params))
                self._robot_refused.add(record.trial_id)
            self._robot_refusals += 1
        elif record.trial_id not in self._robot_failures:
            self._robot_failures.append(record.trial_id)

    # ------------------------------------------------------------------ decisions
    def _budget_left(self, fidelity: str) -> bool:
        f = self.study.fidelities[fidelity]
        if not f.enabled:
            return False
        b = self.study.budget
        limit = b.max_sim_trials if fidelity == "sim" else b.max_real_trials
        if limit is not None and self._submitted_by[fidelity] >= limit:
            return False
        if b.max_cost is not None and self._spent + f.cost > b.max_cost:
            return False
        # Never more evaluations in flight than the iteration limit leaves.
        return len(self.opt.told) + len(self._pending) < self.study.termination.max_iterations

    def _sims_stood_down(self) -> str | None:
        """Why no simulation is asked although the sim budget may be left: MAX_FAILURES_IN_A_ROW sim trials
        failed since the last one done (None: they may run)."""
        n = len(self._sim_failures)
        return f"the last {n} sim trials failed" if n >= MAX_FAILURES_IN_A_ROW else None

    def _sims_may_run(self) -> bool:
        return self._budget_left("sim") and self._sims_stood_down() is None

    def stop_reason(self) -> str | None:
        told = len(self.opt.told)
        if told >= self.study.termination.max_iterations:
            return "max_iterations"
        real = self.opt.told_real() if self.study.fidelities["real"].enabled else None
        if self.stopping.should_stop(told, real):
            return "entropy"
        sims_down = self._sims_stood_down() if self._budget_left("sim") else None
        if not self._sims_may_run() and not self._budget_left("real") and not self._pending:
            return sims_down or "budget"
        if self._no_safe_real_at == told and not self._pending and not self._sims_may_run():
            # Nothing will change the models any more: no trial runs, no simulation may be asked.
            return self._stood_down or (f"no safe real candidate and {sims_down}" if sims_down else
                                        "no safe real candidate and no simulation left")
        return None

    def _free(self) -> bool:
        """Is an ask a free choice between the fidelities (see the module docstring)?"""
        return not self.study.fidelities["real"].enabled

    def _submit(self, s: Suggestion, fidelity: str, free: bool) -> str:
        params = {name: float(v) for name, v in zip(self.study.param_names, s.x)}
        filtered = self.stopping.update(float(s.stop_value)) if free else None
        meta = {"delta_h": float(s.gain), "gain_per_cost": float(s.gain_per_cost), "entropy": float(s.entropy),
                "gains": {k: float(v) for k, v in s.gains.items()}, "free": free, "filtered": filtered,
                "told": len(self.opt.told), "choice": s.choice, "stop_value": float(s.stop_value)}
        if not self._settings_recorded:  # once per daemon process: what a resume compares its study with
            meta["settings"] = self.study.settings()
        repeats = self.study.fidelities[fidelity].repeats
        trial_seed = (self.seed * 1_000_003 + self._submitted) % 2**31
        trial_id = self.client.submit(self.study.name, fidelity, params, repeats=repeats, seed=trial_seed,
                                      meta=meta)
        self._settings_recorded = True
        self._submitted += 1
        self._count(trial_id, fidelity)
        self._pending[trial_id] = _Pending(trial_id, np.asarray(s.x, float), fidelity)
        log.info("submitted %s %s %s (ΔH/w %.4g)", fidelity, trial_id, params, s.gain_per_cost)
        return trial_id

    def _withdraw(self, s: Suggestion) -> None:
        """Undo an ask that is not submitted, so that it counts neither as pending nor as a decision."""
        self.opt.withdraw(s)

    def schedule(self, workers: list[dict[str, Any]]) -> None:
        """Offer the robot a trial, then fill the free sim slots (or, sequential, one trial at a time)."""
        if self.sequential:
            return self._schedule_sequential(workers)
        alive = [w for w in workers if w.get("alive")]
        sim_slots = sum(w["fidelity"] == "sim" for w in alive) + self.study.sim_slots_extra
        robot_alive = any(w["fidelity"] == "real" for w in alive)
        pending = [p.fidelity for p in self._pending.values()]
        free_sim = sim_slots - pending.count("sim") if self._sims_may_run() else 0
        self._robot_waiting = None
        if robot_alive and "real" not in pending and self._budget_left("real"):
            self._offer_robot(free_sim > 0)
            pending = [p.fidelity for p in self._pending.values()]
            free_sim = sim_slots - pending.count("sim") if self._sims_may_run() else 0
        elif "real" in pending:
            stuck = [p.trial_id for p in self._pending.values()
                     if p.fidelity == "real" and p.trial_id in self._interrupted]
            if stuck:
                self._robot_waiting = (f"real trial {stuck[0]} was interrupted; an operator decides: "
                                       f"simreal trials retry {stuck[0]} | simreal trials abandon {stuck[0]}")
        elif not robot_alive and self.study.fidelities["real"].enabled:
            self._robot_waiting = "no robot worker"
        for _ in range(max(0, free_sim)):
            if not self._sims_may_run():
                break
            self._submit(self.opt.ask(fidelity="sim"), "sim", free=self._free())

    def _schedule_sequential(self, workers: list[dict[str, Any]]) -> None:
        """The paper's loop: one trial in flight at a time, each a free choice between the fidelities."""
        if self._pending:
            return
        alive = [w for w in workers if w.get("alive")]
        robot = any(w["fidelity"] == "real" for w in alive) and self._budget_left("real")
        sim = any(w["fidelity"] == "sim" for w in alive) and self._sims_may_run()
        if robot and self._check_gave_up():
            robot = False
        if robot:
            try:
                s = self.opt.ask(available=None if sim else ("real",),
                                 max_fall_probability=self.study.max_fall_probability)
                if s.fidelity == "real" and not self._passes_check(s):
                    return  # refused: the next tick asks again
                self._submit(s, s.fidelity, free=True)
                return
            except NoFeasiblePoint:
                self._no_safe_real()
        if sim:
            self._submit(self.opt.ask(fidelity="sim"), "sim", free=not robot)

    def _no_safe_real(self) -> None:
        """The robot's ask found no safe real point: it waits, and `stop_reason` may end the study."""
        self._robot_waiting = "no real candidate is safe (fall model, safe set)"
        self._no_safe_real_at = len(self.opt.told)

    def _offer_robot(self, sim_slot_free: bool) -> None:
        if self._check_gave_up():
            return
        sim_ok = self._sims_may_run()
        # An ask is a function of the told, pending and refused points (its random starts are seeded by
        # their counts): in the same state it gives the same answer. Asked again at every tick while the robot
        # waited for a sim slot, it took 20–60 % of a core beside the robot's 100 Hz loop.
        state = (len(self.opt.told), frozenset(self._pending), len(self.opt.refused), sim_ok)
        if not sim_slot_free and self._robot_declined == state:
            self._robot_waiting = "ΔH_real/w_real below the best sim's"
            return
        try:
            s = self.opt.ask(available=None if sim_ok else ("real",),
                             max_fall_probability=self.study.max_fall_probability)
        except NoFeasiblePoint:
            self._no_safe_real()
            return
        if s.fidelity == "real":
            if self._passes_check(s):
                self._submit(s, "real", free=True)
        elif sim_slot_free:
            self._submit(s, "sim", free=True)  # the best use of the moment is a simulation, and a slot is free
            self._robot_waiting = "ΔH_real/w_real below the best sim's"
        else:
            self._withdraw(s)
            self._robot_waiting = "ΔH_real/w_real below the best sim's"
            self._robot_declined = state

    def _check_gave_up(self) -> bool:
        """MAX_REFUSALS_IN_A_ROW real candidates refused since the last told trial: the robot waits as if no
        real point were safe (`stop_reason` may end the study), until a result changes the models. The same,
        with the reason as the study's stop, for MAX_REFUSALS_IN_A_ROW real trials the robot itself refused
        (its limits do not change with the models) or MAX_FAILURES_IN_A_ROW that failed, since the last one
        it walked."""
        self._stood_down = None
        if self._robot_refusals >= MAX_REFUSALS_IN_A_ROW:
            self._stood_down = f"the robot refused the last {self._robot_refusals} real trials"
            self._robot_waiting = (f"{self._stood_down} (outside its limits: widen them with `simreal worker "
                                   "robot --limit`, or narrow the study's bounds)")
        elif len(self._robot_failures) >= MAX_FAILURES_IN_A_ROW:
            last = self._robot_failures[-1]
            self._stood_down = f"the robot's last {len(self._robot_failures)} real trials failed"
            self._robot_waiting = (f"{self._stood_down}; it stands down until one is walked: see why with "
                                   f"`simreal trials show {last}`, then `simreal trials retry {last}`")
        if self._stood_down is not None:
            self._no_safe_real_at = len(self.opt.told)  # as `_no_safe_real`: `stop_reason` may end the study
            return True
        told, n = self._refused_streak
        if told == len(self.opt.told) and n >= MAX_REFUSALS_IN_A_ROW:
            self._no_safe_real()
            self._robot_waiting = f"the safety check refused the last {n} real candidates"
            return True
        return False

    def _passes_check(self, s: Suggestion) -> bool:
        """The pre-trial check (workers/sim/safety_check.py) of a real suggestion. Refused: withdrawn, told
        to the optimizer as refused (its fall model and safe set learn it), kept in the result."""
        if self.check is None:
            return True
        params = {name: float(v) for name, v in zip(self.study.param_names, s.x)}
        seed = (self.seed * 1_000_003 + self._submitted + 7919 * (len(self._refused) + 1)) % 2**31
        result = self.check.run(self._check_task, params, seed)
        if result.passed:
            log.info("safety check of %s: %s", params, result.describe())
            return True
        self.opt.withdraw(s)
        self.opt.tell_refused(s.x)
        told = len(self.opt.told)
        self._refused_streak = (told, (self._refused_streak[1] if self._refused_streak[0] == told else 0) + 1)
        self._refused.append({"params": params, "falls": result.falls, "walks": result.walks, "told": told})
        self._robot_waiting = f"the safety check refused {params} ({result.falls} of {result.walks} walks fell)"
        log.warning("real candidate %s %s", params, result.describe())
        return False

    # ------------------------------------------------------------------ the loop
    def snapshot(self, stopped_by: str | None = None, workers: list | None = None) -> Snapshot:
        status = {} if workers is not None else self.client.status()
        workers = workers if workers is not None else status.get("workers", [])
        counts: dict[str, dict[str, int]] = {"sim": {}, "real": {}}
        for record in self.client.trials(study=self.study.name):
            per = counts.setdefault(record.fidelity, {})
            per[record.state] = per.get(record.state, 0) + 1
        term = self.stopping
        return Snapshot(
            study=self.study.name, counts=counts,
            workers=[w for w in workers if w.get("alive")], told=len(self.opt.told), falls=dict(self._falls),
            last_delta_h=term.values[-1] if term.values else None,
            filtered=term.filtered[-1] if term.filtered else None, threshold=term.threshold,
            max_iterations=term.max_iterations, recommendation=self.recommendation(),
            elapsed_s=time.monotonic() - self._started, remaining_s=self._estimate_remaining(),
            stopped_by=stopped_by, robot_waiting=self._robot_waiting,
            study_elapsed_s=None if self._first_created is None else max(0.0, time.time() - self._first_created))

    def recommendation(self) -> dict[str, Any] | None:
        if not self.opt.told:
            return None
        if self._recommendation is None:
            x, mean, std = self.opt.recommend(self.study.max_fall_probability)
            self._recommendation = {"params": {n: float(v) for n, v in zip(self.study.param_names, x)},
                                    "predicted_cost": mean, "predicted_std": std}
        return self._recommendation

    def _estimate_remaining(self) -> float | None:
        """Seconds left: iterations to the entropy threshold (log-linear trend of the filtered value, capped
        by the iteration limit) times the recent seconds per result."""
        term, told = self.stopping, len(self.opt.told)
        if len(self._told_times) < 3:
            return None
        recent = self._told_times[-10:]
        per_result = (recent[-1] - recent[0]) / max(1, len(recent) - 1)
        left = term.max_iterations - told
        f = [v for v in term.filtered[-15:] if v > 0]
        if len(f) >= 5 and term.threshold > 0:
            slope = np.polyfit(np.arange(len(f)), np.log(f), 1)[0]
            if slope < 0:
                left = min(left, max(0, int(math.ceil((math.log(term.threshold) - math.log(f[-1])) / slope))))
        left = max(left, term.min_iterations - told, 0)
        return left * per_result

    def run(self, stop_requested: Callable[[], bool] = lambda: False) -> dict[str, Any]:
        """Rebuild, then decide at every event until the stopping point; drain, recommend, write."""
        self.rebuild()
        cursor = 0
        reason = None
        while reason is None:
            if stop_requested():
                reason = "stopped by the operator"
                break
            status = self.client.status()
            self.take_in_flight()
            for record in self._finished_since(cursor):
                cursor = max(cursor, record.finish_seq)
                self.handle_finished(record)
            reason = self.stop_reason()
            if reason is None:
                self.schedule(status.get("workers", []))
            if self.on_progress:
                self.on_progress(self.snapshot(workers=status.get("workers", [])))
            if reason is None:
                for record in self._finished_since(cursor, wait=self.tick_s):
                    cursor = max(cursor, record.finish_seq)
                    self.handle_finished(record)
        return self.finish(reason, cursor)

    def _finished_since(self, cursor: int, wait: float = 0.0) -> list[Any]:
        return self.client.finished(self.study.name, after=cursor, wait=wait)

    def finish(self, reason: str, cursor: int) -> dict[str, Any]:
        """Abandon what has not started, wait for what runs, tell it, recommend and write the result.

        Stopped by the operator, the queued trials stay queued: a resumed run picks them up."""
        operator = reason == "stopped by the operator"
        for trial_id in [] if operator else [p.trial_id for p in self._pending.values() if p.ours]:
            record = self.client.get(trial_id)
            if record.state == "queued":
                self.client.abandon(trial_id, reason=f"{STUDY_STOPPED}{reason})")
        deadline = time.monotonic() + self.drain_timeout_s
        while self._pending and time.monotonic() < deadline and not operator:
            running = [p for p in self._pending.values() if self.client.get(p.trial_id).state == "running"]
            if not running:
                break
            for record in self._finished_since(cursor, wait=self.tick_s):
                cursor = max(cursor, record.finish_seq)
                self.handle_finished(record)
        for record in self._finished_since(cursor):
            cursor = max(cursor, record.finish_seq)
            self.handle_finished(record)
        snap = self.snapshot(stopped_by=reason)
        result = self.result(snap)
        if self.out_dir is not None:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            tmp = self.out_dir / "result.json.tmp"  # a report read meanwhile never sees half a file
            tmp.write_text(json.dumps(result, indent=2) + "\n")
            tmp.replace(self.out_dir / "result.json")
        if self.on_progress:
            self.on_progress(snap)
        return result

    def result(self, snap: Snapshot) -> dict[str, Any]:
        return {
            "study": self.study.name, "stopped_by": snap.stopped_by, "iterations": snap.told,
            "trials": snap.counts, "falls": snap.falls, "recommendation": snap.recommendation,
            "filtered_delta_h": snap.filtered, "threshold": snap.threshold, "elapsed_s": round(snap.elapsed_s, 3),
            # over restarts: from the first trial queued to now (with the time it stood still); this process alone
            # without a restart
            "study_elapsed_s": round(snap.elapsed_s if snap.study_elapsed_s is None else snap.study_elapsed_s, 3),
            "seed": self.seed, "refused_by_check": list(self._refused),
        }
