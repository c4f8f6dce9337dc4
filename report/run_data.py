"""Load a run folder: the ledger's trials, the study as run, the result and the optimizer's decisions.

    DIR/ledger.sqlite   the broker's ledger (read-only: a broker may still hold it)
    DIR/study.toml      the study as run (`simreal.studies.parse_study`)
    DIR/result.json     what the daemon wrote at its stopping point (optional: a stopped run has none; a
                        run resumed after it and not finished since holds the earlier stop's, which is not
                        used: `result_note` says so)
    DIR/run.json        the run's seed and schedule (`simreal run`; optional)

A *decision* is one trial request of the daemon with the numbers it chose by (the trial's `meta`:
E[ΔH] of the chosen point, ΔH/w, H(p_min), ΔH_i/w_i per fidelity, the filtered value F_t, the number
of trials told at that moment). Older ledgers without `meta` give trials and no decisions.
"""
from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from simreal.studies import Study, parse_study


class RunError(ValueError):
    """A folder that is not a readable run; the message says what is missing."""


NO_COST = "done without a finite cost"  # the counts' name for a done trial the report cannot tell


def _finite(cost: float | None) -> bool:
    return cost is not None and math.isfinite(cost)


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
    result: dict[str, Any] = field(default_factory=dict)  # {} when absent or from an earlier stop
    seed: int = 0  # the run's seed (run.json, else result.json, else 0): the optimizer's random streams
    result_note: str | None = None  # why result.json is not used (a stop before the ledger's last results)

    # ------------------------------------------------------------------ views
    @property
    def kind(self) -> str:
        return str(self.study.task.get("kind"))

    @property
    def names(self) -> tuple[str, ...]:
        return self.study.param_names

    @property
    def done(self) -> list[TrialRow]:
        """Done trials in the order the daemon told them (finish order); those without a finite cost (a
        damaged ledger: the broker records none such) are not told: `no_cost`."""
        return sorted((t for t in self.trials if t.state == "done" and _finite(t.cost)),
                      key=lambda t: (t.finish_seq, t.finished or 0.0))

    @property
    def no_cost(self) -> list[TrialRow]:
        """Trials in state done whose cost is missing or not finite: left out of every model and count."""
        return [t for t in self.trials if t.state == "done" and not _finite(t.cost)]

    def x(self, trial: TrialRow) -> np.ndarray:
        return np.array([float(trial.params[n]) for n in self.names])

    def counts(self) -> dict[str, dict[str, int]]:
        """Trials per fidelity and state."""
        out: dict[str, dict[str, int]] = {"sim": {}, "real": {}}
        for t in self.trials:
            per = out.setdefault(t.fidelity, {})
            state = t.state if t.state != "done" or _finite(t.cost) else NO_COST
            per[state] = per.get(state, 0) + 1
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


def _cost(value: Any) -> float | None:
    """The ledger's cost as a float, None when it is missing or no number (a damaged row)."""
    try:
        return None if value is None else float(value)
    except (TypeError, ValueError):
        return None


def _json_object(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RunError(f"{path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise RunError(f"{path} is not a JSON object")
    return data


def _trial_row(trial: Any) -> TrialRow:
    attempts = getattr(trial, "attempts", None) or []
    return TrialRow(
        trial_id=trial.trial_id, fidelity=trial.fidelity, params={k: float(v) for k, v in trial.params.items()},
        state=trial.state, cost=_cost(trial.cost), costs=list(trial.costs or []),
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
    result_path, run_path = run_dir / "result.json", run_dir / "run.json"
    if result_path.is_file():
        result = _json_object(result_path)
    options = _json_object(run_path) if run_path.is_file() else {}
    seed = options.get("seed", result.get("seed", 0))
    run = RunData(run_dir=run_dir, study=study, trials=rows, seed=int(seed) if isinstance(seed, int) else 0)
    told, n_done = result.get("iterations"), len(run.done) + len(run.no_cost)
    if isinstance(told, int) and told > n_done:
        # The daemon tells each done trial once and done is final: a ledger with fewer is older than result.json,
        # not a resumed run - typically ledger.sqlite copied while the broker ran, without its -wal file.
        run.result_note = (f"the ledger holds {n_done} results, fewer than the {told} that result.json "
                           f"({result.get('stopped_by')}) was written after: the ledger is older than result.json "
                           f"(ledger.sqlite copied while the broker ran, without its -wal file, misses the last "
                           f"commits; copy it with the broker stopped); result.json's stop and recommendation are "
                           f"not used")
    elif isinstance(told, int) and told != n_done:
        # A run stopped (result.json written), resumed and not finished since (killed), or a trial that
        # finished after the daemon wrote it: its stopping point and recommendation are not the ledger's.
        run.result_note = (f"result.json is from an earlier stop ({result.get('stopped_by')} after {told} "
                           f"results); the ledger holds {n_done} (resumed and not finished since, or a trial "
                           f"finished after the daemon stopped): its stop and recommendation are not used")
    else:
        run.result = result
    return run
