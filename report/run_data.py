"""Load a run folder: the ledger's trials, the study as run, the result and the optimizer's decisions.

    DIR/ledger.sqlite   the broker's ledger (read-only: a broker may still hold it)
    DIR/study.toml      the study as run (`simreal.studies.parse_study`)
    DIR/result.json     what the daemon wrote at its stopping point (optional: a stopped run has none)

A *decision* is one trial request of the daemon with the numbers it chose by (the trial's `meta`:
E[ΔH] of the chosen point, ΔH/w, H(p_min), ΔH_i/w_i per fidelity, the filtered value F_t, the number
of trials told at that moment). Older ledgers without `meta` give trials and no decisions.
"""
from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from simreal.studies import Study, parse_study


class RunError(ValueError):
    """A folder that is not a readable run; the message says what is missing."""


@dataclass(frozen=True)
class TrialRow:
    """One trial of the run's study, as the report uses it."""

    trial_id: str
    fidelity: str
    params: dict[str, float]
    state: str
    cost: float | None
    costs: list[float]
    fell: bool
    components: dict[str, float]
    created: float
    finished: float | None
    finish_seq: int
    workers: list[str]
    meta: dict[str, Any]


@dataclass
class RunData:
    run_dir: Path
    study: Study
    trials: list[TrialRow]  # in submission order
    result: dict[str, Any] = field(default_factory=dict)

    # ------------------------------------------------------------------ views
    @property
    def kind(self) -> str:
        return str(self.study.task.get("kind"))

    @property
    def names(self) -> tuple[str, ...]:
        return self.study.param_names

    @property
    def done(self) -> list[TrialRow]:
        """Done trials in the order the daemon told them (finish order)."""
        return sorted((t for t in self.trials if t.state == "done" and t.cost is not None),
                      key=lambda t: (t.finish_seq, t.finished or 0.0))

    def x(self, trial: TrialRow) -> np.ndarray:
        return np.array([float(trial.params[n]) for n in self.names])

    def counts(self) -> dict[str, dict[str, int]]:
        """Trials per fidelity and state."""
        out: dict[str, dict[str, int]] = {"sim": {}, "real": {}}
        for t in self.trials:
            per = out.setdefault(t.fidelity, {})
            per[t.state] = per.get(t.state, 0) + 1
        return out

    def falls(self) -> dict[str, int]:
        out = {"sim": 0, "real": 0}
        for t in self.done:
            out[t.fidelity] = out.get(t.fidelity, 0) + int(t.fell)
        return out

    def decisions(self) -> list[dict[str, Any]]:
        """The daemon's decisions in the order it made them (trials with a `delta_h` in their meta)."""
        rows = []
        for t in sorted(self.trials, key=lambda t: t.created):
            if "delta_h" in t.meta:
                rows.append({"trial_id": t.trial_id, "fidelity": t.fidelity, **t.meta})
        return rows


def _trial_row(trial: Any) -> TrialRow:
    attempts = getattr(trial, "attempts", None) or []
    return TrialRow(
        trial_id=trial.trial_id, fidelity=trial.fidelity, params={k: float(v) for k, v in trial.params.items()},
        state=trial.state, cost=None if trial.cost is None else float(trial.cost), costs=list(trial.costs or []),
        fell=bool(trial.fell), components=dict(trial.components or {}), created=float(trial.created),
        finished=trial.finished, finish_seq=int(trial.finish_seq or 0),
        workers=[str(a.get("worker")) for a in attempts if isinstance(a, dict)],
        meta=dict(getattr(trial, "meta", None) or {}))


def load_run(run_dir: Path | str) -> RunData:
    """Read DIR's study, ledger and result; RunError names what is missing or unreadable."""
    from simreal.broker.ledger import read_ledger

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        raise RunError(f"{run_dir} is not a folder")
    study_path, ledger_path = run_dir / "study.toml", run_dir / "ledger.sqlite"
    if not study_path.is_file():
        raise RunError(f"{run_dir} holds no study.toml: not a run folder of `simreal run`")
    if not ledger_path.is_file():
        raise RunError(f"{run_dir} holds no ledger.sqlite: the run has not started")
    study = parse_study(study_path.read_text(), str(study_path))
    try:
        _, trials = read_ledger(str(ledger_path))
    except Exception as exc:  # sqlite3.DatabaseError and friends: say which file
        raise RunError(f"cannot read the ledger {ledger_path}: {exc}") from None
    rows = [_trial_row(t) for t in trials if t.study == study.name]
    result: dict[str, Any] = {}
    result_path = run_dir / "result.json"
    if result_path.is_file():
        try:
            result = json.loads(result_path.read_text())
        except json.JSONDecodeError as exc:
            raise RunError(f"{result_path} is not valid JSON: {exc}") from None
    return RunData(run_dir=run_dir, study=study, trials=rows, result=result)
