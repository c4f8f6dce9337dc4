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


NO_COST = "done without a finite cost or gains"  # the counts' name for a done trial the report cannot tell


def _finite(cost: float | None) -> bool:
    return cost is not None and math.isfinite(cost)


def _tellable(trial: TrialRow) -> bool:
    """A finite cost at finite gains: what the optimizer can be told (it refuses anything else)."""
    return _finite(trial.cost) and all(math.isfinite(v) for v in trial.params.values())


@dataclass(frozen=True)
class TrialRow:
    """One trial of the run's study, as the report uses it."""

    trial_id: str
    fidelity: str
    params: dict[str, float]  # nan where the ledger holds no number (a damaged row)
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
        """Done trials in the order the daemon told them (finish order); those without a finite cost or
        gains (a damaged ledger: the broker records none such) are not told: `no_cost`."""
        return sorted((t for t in self.trials if t.state == "done" and _tellable(t)),
                      key=lambda t: (t.finish_seq, t.finished or 0.0))

    @property
    def no_cost(self) -> list[TrialRow]:
        """Trials in state done whose cost or gains are missing or not finite: left out of every model and count."""
        return [t for t in self.trials if t.state == "done" and not _tellable(t)]

    def x(self, trial: TrialRow) -> np.ndarray:
        return np.array([float(trial.params[n]) for n in self.names])

    def counts(self) -> dict[str, dict[str, int]]:
        """Trials per fidelity and state."""
        out: dict[str, dict[str, int]] = {"sim": {}, "real": {}}
        for t in self.trials:
            per = out.setdefault(t.fidelity, {})
            state = t.state if t.state != "done" or _tellable(t) else NO_COST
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


def _read(path: Path) -> str:
    try:
        return path.read_text()
    except OSError as exc:  # no permission, a folder by that name: not a write error of the report
        raise RunError(f"cannot read {path}: {exc}") from None


def _json_object(path: Path) -> dict[str, Any]:
    try:
        data = json.loads(_read(path))
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise RunError(f"{path} is not valid JSON: {exc}") from None
    if not isinstance(data, dict):
        raise RunError(f"{path} is not a JSON object")
    return data


def finite_number(value: Any) -> bool:
    """A finite JSON number (not a bool: json gives true/false as bool, a subclass of int)."""
    return isinstance(value, (int, float)) and not isinstance(value, bool) and math.isfinite(value)


def _check_result(result: dict[str, Any], path: Path, study: Study) -> None:
    """RunError naming the first field of result.json that the report would misread: the report takes its stop,
    recommendation and refusals as they are, so a garbled or hand-edited file, or one of another study, must
    not end in a traceback or in a table of wrong numbers."""
    def bad(what: str) -> RunError:
        return RunError(f"{path}: {what} (a damaged result.json? moved aside, the report recommends from the ledger)")

    if "study" in result and result["study"] != study.name:  # more likely study.toml is not the study as run
        raise RunError(f"{path} is of study {result['study']!r}, and study.toml is study {study.name!r}: put the "
                       f"study as run in study.toml (`simreal optimize --out DIR` writes it, with its --set overrides)")
    told = result.get("iterations")
    if told is not None and (isinstance(told, bool) or not isinstance(told, int) or told < 0):
        raise bad(f"iterations {told!r} is not a count")
    if not isinstance(result.get("stopped_by", ""), (str, type(None))):
        raise bad(f"stopped_by {result['stopped_by']!r} is not a reason")
    if not isinstance(result.get("refused_by_check", []), (list, type(None))):
        raise bad(f"refused_by_check {result['refused_by_check']!r} is not a list")
    seed = result.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int):
        raise bad(f"seed {seed!r} is not an integer")
    rec = result.get("recommendation")
    if rec is None:
        return
    params = rec.get("params") if isinstance(rec, dict) else None
    if not isinstance(params, dict):
        raise bad("recommendation has no params")
    missing = [n for n in study.param_names if not finite_number(params.get(n))]
    if missing:
        raise bad(f"recommendation has no finite value for {', '.join(missing)}")
    for key in ("predicted_cost", "predicted_std"):
        if not finite_number(rec.get(key)):
            raise bad(f"recommendation's {key} {rec.get(key)!r} is not a finite number")


def _canonical(spec: Any) -> str:
    """A spec as the ledger holds it (JSON: tuples become lists), in one key order."""
    return json.dumps(json.loads(json.dumps(spec)), sort_keys=True)


def _trial_row(trial: Any) -> TrialRow:
    attempts = getattr(trial, "attempts", None) or []
    return TrialRow(
        trial_id=trial.trial_id, fidelity=trial.fidelity,
        params={k: math.nan if (c := _cost(v)) is None else c
                for k, v in (trial.params if isinstance(trial.params, dict) else {}).items()},
        state=trial.state, cost=_cost(trial.cost), costs=list(trial.costs or []), fell=bool(trial.fell),
        components=dict(trial.components) if isinstance(trial.components, dict) else {}, created=float(trial.created),
        finished=trial.finished, finish_seq=int(trial.finish_seq or 0),
        workers=[str(a.get("worker")) for a in attempts if isinstance(a, dict)],
        meta=dict(trial.meta) if isinstance(getattr(trial, "meta", None), dict) else {})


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
    try:
        study = parse_study(_read(study_path), str(study_path))
    except UnicodeDecodeError as exc:  # binary garbage, not a TOML file
        raise RunError(f"{study_path} is not a text file: {exc}") from None
    # result.json before the ledger: a live run's daemon may tell more trials and write result.json between the
    # two reads, and a ledger read first would then look older than result.json (a copy without its -wal file)
    result: dict[str, Any] = {}
    result_path, run_path = run_dir / "result.json", run_dir / "run.json"
    if result_path.is_file():
        result = _json_object(result_path)
        _check_result(result, result_path, study)
    options = _json_object(run_path) if run_path.is_file() else {}
    seed = options.get("seed", result.get("seed", 0))
    if isinstance(seed, bool) or not isinstance(seed, int):  # another seed would rebuild another posterior
        raise RunError(f"{run_path}: seed {seed!r} is not an integer")
    try:
        studies, trials = read_ledger(str(ledger_path))
    except Exception as exc:  # sqlite3.DatabaseError and friends: say which file
        raise RunError(f"cannot read the ledger {ledger_path}: {exc}") from None
    rows = [_trial_row(t) for t in trials if t.study == study.name]
    others = sorted({t.study for t in trials} | set(studies))
    if not rows and others and study.name not in others:  # not "no trial yet": another study's ledger
        raise RunError(f"{ledger_path} holds no study {study.name!r} (it holds {', '.join(map(repr, others))}): "
                       f"{study_path} is not the study this ledger ran")
    ran = studies.get(study.name)
    if ran is not None and _canonical(ran) != _canonical(study.broker_spec()):
        # e.g. the shipped study file for a run with --set task.sequence.forward_s=2: the report walked the shipped
        # 10 s walk and compared it with the model of 5 s walks (its "improvement" figures were of another task)
        from simreal.broker.dispatch import spec_differences

        raise RunError(f"{study_path} is not the study this ledger ran ({spec_differences(ran, study.broker_spec())}):"
                       f" put the study as run in study.toml (`simreal optimize --out DIR` writes it, with its --set "
                       f"overrides)")
    missing = sorted({n for t in rows for n in study.param_names if n not in t.params})
    if missing:  # the same name, other parameters: the posterior would be built over the wrong space
        raise RunError(f"{ledger_path}: trials of study {study.name!r} have no value for {', '.join(missing)}: "
                       f"{study_path} is not the study this ledger ran (its parameters changed)")
    run = RunData(run_dir=run_dir, study=study, trials=rows, seed=seed)
    told, n_done = result.get("iterations"), len(run.done) + len(run.no_cost)
    if isinstance(told, int) and told > n_done:
        # The daemon tells each done trial once and done is final: a ledger with fewer is older than result.json,
        # not a resumed run - typically ledger.sqlite copied while the broker ran, without its -wal file.
        run.result_note = (f"the ledger holds {n_done} results, fewer than the {told} that result.json "
                           f"({result.get('stopped_by')}) was written after: the ledger is older than result.json "
                           f"(ledger.sqlite copied while the broker ran, without its -wal file, misses the last "
                           f"commits; `simreal trials backup --ledger PATH DEST` copies it whole, also while the broker "
                           f"runs); result.json's stop and recommendation are not used")
    elif isinstance(told, int) and told != n_done:
        # A run stopped (result.json written), resumed and not finished since (killed), or a trial that
        # finished after the daemon wrote it: its stopping point and recommendation are not the ledger's.
        run.result_note = (f"result.json is from an earlier stop ({result.get('stopped_by')} after {told} "
                           f"results); the ledger holds {n_done} (resumed and not finished since, or a trial "
                           f"finished after the daemon stopped): its stop and recommendation are not used")
    else:
        run.result = result
    return run
