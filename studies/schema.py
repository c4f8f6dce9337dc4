"""The study schema: TOML → a validated `Study`.

Sections (all but `name`, `[task]` and `[parameters]` optional):

    name = "ankle2d"
    [task]            kind = "gait" (scenario = a name of workers/gait/scenarios.py) | "function" (function =
                      "forrester" | "branin"); sequence = {on_spot_s, forward_s, forward_speed} (gait: the walk,
                      WalkSequence's fields, finite, each phase 0–MAX_PHASE_S s); any further keys travel to the
                      workers with every trial
    [parameters]      NAME = [low, high]  (one per parameter of the scenario or function, all of them; low < high;
                      bounds beyond the scenario's [0, x_max] are allowed for the simulation; a robot
                      worker walks only inside its own limits, the scenario's box unless its operator
                      sets others: workers/robot/limits.py)
    [fidelities.sim]  cost = w_sim (10), repeats = N (3; at most MAX_REPEATS, the broker's limit), enabled = true
    [fidelities.real] cost = w_real (50), repeats = 1, enabled = true
    [model]           lengthscale_fraction l/x_range (1/8), alpha (0.25), sigma_sim, sigma_error,
                      mean_sim, mean_error, noise_sim, noise_error (std; σ²_real = σ²_sim + σ²_ε),
                      representers (50),
                      hyperparameters = "fixed" | "fit" | "fit_lengthscales"
    [termination]     velocity v (0.9), threshold, min_iterations, max_iterations, min_real_trials (0):
                      the entropy criterion stops a study with a robot only after that many real trials
                      (capped at max_iterations and budget.max_real_trials)
    [budget]          max_sim_trials, max_real_trials, max_cost (Σ w_i over told trials)
    [safety]          max_fall_probability (0.2): no real trial where the sim fall model predicts more;
                      max_real_cost = J_safe (off): real trials only where μ_real + β σ_real ≤ J_safe or
                      at safe_start = {NAME = value, ...} (gains known to walk); confidence = β (3);
                      step = r: at most r (fraction of the ranges) from safe_start or a real trial that stood;
                      anchor_margin = m (off): only from a trial that stood whose μ_real is within m of the best;
                      recommend_fall_cost = S_fall (off): recommend argmin (1 − P_fall) μ_real + P_fall S_fall
    [safety.check]    repeats = M (8), max_falls (0), sim = {SimConfig field = value, ...}: before a real
                      trial its gains walk M times in a pessimistic simulation (what the robot has and the
                      nominal simulator lacks, e.g. command_latency_cycles; SimConfig checks each value, and
                      mass_scale's link kinds are the robot model's); refused if more fall (gait only);
                      fall_evidence (true): a refusal is also a simulated fall for the fall model
    [schedule]        sim_slots_extra (0): trials queued beyond the live sim workers
"""
from __future__ import annotations

import copy
import dataclasses
import math
import re
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

from simreal.studies import toml_writer
from simreal.workers.gait.sequence import WalkSequence

# The broker's limit on a trial's repeats (protocol/messages.py, `submit.repeats`: integer(1, 100_000)): a study
# asking for more would have every submit refused mid-study. tests/studies checks the two agree.
MAX_REPEATS = 100_000


class StudyError(ValueError):
    """A study file that cannot be run; the message names the offending key."""


@dataclass(frozen=True)
class Fidelity:
    cost: float
    repeats: int
    enabled: bool


@dataclass(frozen=True)
class Model:
    lengthscale_fraction: float = 0.125
    alpha: float = 0.25
    sigma_sim: float = 2.48
    sigma_error: float = 2.07
    mean_sim: float = 53.3502
    mean_error: float = -37.1385
    noise_sim: float = 0.001
    noise_error: float = 0.05
    representers: int = 50
    hyperparameters: str = "fixed"


@dataclass(frozen=True)
class Termination:
    velocity: float = 0.9
    threshold: float = 0.05
    min_iterations: int = 20
    max_iterations: int = 150
    min_real_trials: int = 0


@dataclass(frozen=True)
class Budget:
    max_sim_trials: int | None = None
    max_real_trials: int | None = None
    max_cost: float | None = None


@dataclass(frozen=True)
class SafetyCheck:
    """[safety.check]: the pessimistic simulation a real candidate must pass (workers/sim/safety_check.py)."""

    repeats: int = 8  # M walks
    max_falls: int = 0  # refused if more of the M walks fall
    sim: dict[str, Any] = field(default_factory=dict)  # SimConfig changes from the nominal simulator
    fall_evidence: bool = True  # a refusal is also a sim fall for the fall model (else: only kept out)


@dataclass(frozen=True)
class Study:
    name: str
    task: dict[str, Any]
    bounds: dict[str, tuple[float, float]]
    fidelities: dict[str, Fidelity]
    model: Model = field(default_factory=Model)
    termination: Termination = field(default_factory=Termination)
    budget: Budget = field(default_factory=Budget)
    max_fall_probability: float = 0.2
    safe_cost_limit: float | None = None  # J_safe of the real safe set (optimizer/safety.py)
    safe_confidence: float = 3.0  # β
    safe_start: dict[str, float] | None = None  # S₀: gains known to walk
    safe_step: float | None = None  # r: largest step from S₀ or a real trial that stood (unit cube)
    safe_anchor_margin: float | None = None  # m: grow only from real trials with μ_real ≤ best + m
    recommend_fall_cost: float | None = None  # S_fall of the recommendation's expected cost (None: μ_real)
    safety_check: SafetyCheck | None = None  # the pre-trial check in a pessimistic simulation
    sim_slots_extra: int = 0
    description: str = ""
    source: str = ""  # the TOML text as read, stored with the run

    @property
    def param_names(self) -> tuple[str, ...]:
        return tuple(self.bounds)

    @property
    def bounds_list(self) -> list[tuple[float, float]]:
        return list(self.bounds.values())

    @property
    def costs(self) -> dict[str, float]:
        return {name: f.cost for name, f in self.fidelities.items() if f.enabled}

    def settings(self) -> dict[str, Any]:
        """Everything that steers the optimizer beyond the broker's spec (bounds, task), flat with dotted
        keys as JSON values: the daemon records it with its decisions and names what changed on a resume."""
        flat: dict[str, Any] = {}

        def walk(prefix: str, value: Any) -> None:
            if isinstance(value, dict) and value:
                for key, item in value.items():
                    walk(f"{prefix}.{key}" if prefix else str(key), item)
            else:
                flat[prefix] = list(value) if isinstance(value, tuple) else value

        walk("", {_TOML_NAMES.get(k, k): v for k, v in dataclasses.asdict(self).items() if k not in _NOT_SETTINGS})
        return flat

    def broker_spec(self) -> dict[str, Any]:
        """What the broker keeps of the study and hands to workers with each trial."""
        return {"bounds": {k: [lo, hi] for k, (lo, hi) in self.bounds.items()}, "task": dict(self.task)}


_NOT_SETTINGS = ("name", "task", "bounds", "description", "source")  # the broker's spec, or no setting
_TOML_NAMES = {  # Study fields by the study file's keys
    "max_fall_probability": "safety.max_fall_probability", "safe_cost_limit": "safety.max_real_cost",
    "safe_confidence": "safety.confidence", "safe_start": "safety.safe_start", "safe_step": "safety.step",
    "safe_anchor_margin": "safety.anchor_margin", "recommend_fall_cost": "safety.recommend_fall_cost",
    "safety_check": "safety.check", "sim_slots_extra": "schedule.sim_slots_extra"}
_TOP_KEYS = {"name", "description", "task", "parameters", "fidelities", "model", "termination", "budget",
             "safety", "schedule"}
_FIDELITY_DEFAULTS = {"sim": Fidelity(10.0, 3, True), "real": Fidelity(50.0, 1, True)}


def _check_keys(table: dict, allowed: set[str], where: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise StudyError(f"unknown key '{where}{unknown[0]}' (allowed: {', '.join(sorted(allowed))})")


def _number(value: Any, key: str, *, positive: bool = False, nonneg: bool = False, integer: bool = False):
    if isinstance(value, bool) or not isinstance(value, (int, float)):
        raise StudyError(f"{key} must be a number, not {value!r}")
    if integer and not (isinstance(value, int) or float(value).is_integer()):
        raise StudyError(f"{key} must be a whole number, not {value!r}")
    if not math.isfinite(value):
        raise StudyError(f"{key} must be finite, not {value!r}")
    if positive and value <= 0:
        raise StudyError(f"{key} must be > 0, not {value!r}")
    if nonneg and value < 0:
        raise StudyError(f"{key} must be ≥ 0, not {value!r}")
    return int(value) if integer else float(value)


def _table(data: dict, key: str) -> dict:
    value = data.get(key, {})
    if not isinstance(value, dict):
        raise StudyError(f"[{key}] must be a table")
    return value


def _parse_task(data: dict, bounds: dict[str, tuple[float, float]]) -> dict[str, Any]:
    """[task]: a scenario or function the workers know, the study's parameters exactly its parameters, and for
    a gait a walk sequence that ends."""
    task = data.get("task")
    if not isinstance(task, dict):
        raise StudyError("[task] is required: kind = 'gait' with scenario = ..., or kind = 'function'")
    kind = task.get("kind")
    if kind == "gait":
        from simreal.workers.gait.scenarios import SCENARIOS

        name = task.get("scenario")
        if not isinstance(name, str) or name not in SCENARIOS:
            raise StudyError(f"task.scenario must name a gait scenario, not {name!r}; known: {', '.join(SCENARIOS)}")
        scenario = SCENARIOS[name]
        _check_parameter_names(bounds, scenario.names, f"scenario {name!r}")
        if "sequence" in task:
            _check_sequence(task["sequence"], scenario)
    elif kind == "function":
        from simreal.workers.function.functions import FUNCTIONS

        name = task.get("function")
        if not isinstance(name, str) or name not in FUNCTIONS:
            raise StudyError(f"task.function must name a test function, not {name!r}; "
                             f"known: {', '.join(sorted(FUNCTIONS))}")
        _check_parameter_names(bounds, FUNCTIONS[name].param_names, f"function {name!r}")
    else:
        raise StudyError(f"task.kind must be 'gait' or 'function', not {kind!r}")
    return dict(task)


def _check_parameter_names(bounds: dict[str, tuple[float, float]], names: tuple[str, ...], what: str) -> None:
    """The worker needs a value for each of the scenario's or function's parameters and refuses any other name."""
    unknown = [n for n in bounds if n not in names]
    if unknown:
        raise StudyError(f"parameters.{unknown[0]}: {what} has no such parameter; its parameters are "
                         f"{', '.join(names)}")
    missing = [n for n in names if n not in bounds]
    if missing:
        raise StudyError(f"parameters: {what} needs {', '.join(missing)} too; its parameters are {', '.join(names)}")


def _named(where: str, field_name: str, exc: Exception) -> str:
    """A worker class's error about one field (its message starts with the field's name) as the study's key."""
    text = str(exc)
    return where + text[len(field_name):] if text.startswith(field_name) else f"{where}: {text}"


def _check_sequence(changes: Any, scenario) -> None:
    """task.sequence: WalkSequence's fields only, numbers, and what WalkSequence accepts (finite, each phase
    0–MAX_PHASE_S s: a walk that never ends would hang a sim worker)."""
    known = [f.name for f in dataclasses.fields(WalkSequence)]
    if not isinstance(changes, dict):
        raise StudyError(f"task.sequence must be a table {{{' = .., '.join(known)} = ..}}, not {changes!r}")
    _check_keys(changes, set(known), "task.sequence.")
    for key, value in changes.items():  # one at a time, so that the error names its key
        where = f"task.sequence.{key}"
        number = _number(value, where)
        try:
            scenario.with_sequence(**{key: number})
        except (TypeError, ValueError) as exc:
            raise StudyError(_named(where, key, exc)) from None
    try:  # and together: phases of 0 s each are a walk of no cycle, whose cost ≈ ν(x) would pass for the optimum
        scenario.with_sequence(**{key: float(value) for key, value in changes.items()})
    except (TypeError, ValueError) as exc:
        raise StudyError(f"task.sequence: {exc}") from None


MAX_NAME_LENGTH = 128  # the broker's limit on a study's name (protocol/keys.py, NAME_RE)
_STUDY_NAME_RE = re.compile(rf"[A-Za-z0-9_-]{{1,{MAX_NAME_LENGTH}}}")

MIN_RELATIVE_WIDTH = 1e-6  # a parameter's width against its magnitude: ≥ 4·10⁹ floats across [lo, hi]


def _parse_bounds(data: dict) -> dict[str, tuple[float, float]]:
    params = data.get("parameters")
    if not isinstance(params, dict) or not params:
        raise StudyError("[parameters] is required: NAME = [low, high] for each parameter")
    bounds = {}
    for name, value in params.items():
        key = f"parameters.{name}"
        if not isinstance(value, list) or len(value) != 2:
            raise StudyError(f"{key} must be [low, high], not {value!r}")
        lo, hi = (_number(v, key) for v in value)
        if not lo < hi:
            raise StudyError(f"{key}: bounds reversed or empty ({lo} ≥ {hi}); write [low, high]")
        if not math.isfinite(hi - lo):
            raise StudyError(f"{key}: the range [{lo}, {hi}] is wider than a float holds; narrow it")
        # the optimizer works in [0, 1]: a range this narrow against its values leaves too few floats in it
        if hi - lo < MIN_RELATIVE_WIDTH * max(abs(lo), abs(hi)):
            raise StudyError(f"{key}: the range [{lo}, {hi}] is too narrow for values of this size (its width is "
                             f"below {MIN_RELATIVE_WIDTH:g} of them); rescale or shift the parameter")
        bounds[name] = (lo, hi)
    return bounds


def _parse_fidelities(data: dict) -> dict[str, Fidelity]:
    table = _table(data, "fidelities")
    _check_keys(table, {"sim", "real"}, "fidelities.")
    out = {}
    for name, default in _FIDELITY_DEFAULTS.items():
        sub = table.get(name, {})
        if not isinstance(sub, dict):
            raise StudyError(f"[fidelities.{name}] must be a table")
        _check_keys(sub, {"cost", "repeats", "enabled"}, f"fidelities.{name}.")
        enabled = sub.get("enabled", default.enabled)
        if not isinstance(enabled, bool):
            raise StudyError(f"fidelities.{name}.enabled must be true or false")
        repeats = _number(sub.get("repeats", default.repeats), f"fidelities.{name}.repeats", positive=True,
                          integer=True)
        if repeats > MAX_REPEATS:
            raise StudyError(f"fidelities.{name}.repeats = {repeats} is above the broker's limit of {MAX_REPEATS} "
                             "repeats per trial")
        out[name] = Fidelity(
            cost=_number(sub.get("cost", default.cost), f"fidelities.{name}.cost", positive=True),
            repeats=repeats,
            enabled=enabled,
        )
    if not any(f.enabled for f in out.values()):
        raise StudyError("fidelities: at least one of sim and real must be enabled")
    return out


def _parse_dataclass(cls, table: dict, section: str, checks: dict[str, dict]):
    allowed = set(cls.__dataclass_fields__)
    _check_keys(table, allowed, f"{section}.")
    values = {}
    for key, value in table.items():
        opts = checks.get(key)
        if opts is None:
            values[key] = value
        elif value is None:
            values[key] = None
        else:
            values[key] = _number(value, f"{section}.{key}", **opts)
    return cls(**values)


def apply_overrides(data: dict[str, Any], overrides: dict[str, Any]) -> dict[str, Any]:
    """Set dotted keys (e.g. {"termination.max_iterations": 12}) in a copy of the parsed TOML."""
    out = copy.deepcopy(data)
    for dotted, value in overrides.items():
        *path, leaf = dotted.split(".") if not dotted.startswith("parameters.") else ["parameters",
                                                                                      dotted[len("parameters."):]]
        node = out
        for part in path:
            node = node.setdefault(part, {})
            if not isinstance(node, dict):
                raise StudyError(f"cannot set {dotted}: {part} is not a table")
        node[leaf] = value
    return out


def parse_override(text: str) -> tuple[str, Any]:
    """'KEY=VALUE' with VALUE in TOML syntax (a bare word is taken as a string)."""
    key, sep, raw = text.partition("=")
    if not sep or not key.strip():
        raise StudyError(f"override {text!r} must look like KEY=VALUE, e.g. termination.max_iterations=12")
    try:
        value = tomllib.loads(f"v = {raw.strip()}")["v"]
    except tomllib.TOMLDecodeError:
        value = raw.strip()
    return key.strip(), value


def parse_study(text: str, source_name: str = "<study>", overrides: dict[str, Any] | None = None) -> Study:
    """Parse and validate a study's TOML text (with optional dotted-key overrides)."""
    try:
        data = tomllib.loads(text)
    except tomllib.TOMLDecodeError as err:
        raise StudyError(f"{source_name}: not valid TOML: {err}") from None
    if overrides:
        data = apply_overrides(data, overrides)
        try:
            text = toml_writer.dumps(data)
        except toml_writer.TomlWriteError as err:
            raise StudyError(f"{source_name}: cannot store the study with its overrides: {err}") from None
    _check_keys(data, _TOP_KEYS, "")
    name = data.get("name")
    # the broker's names (protocol/keys.py: ASCII, ≤ 128), less '.': str.isalnum() also took 'förrester' or
    # a 200-letter name, which `simreal run` then failed on with a traceback once its broker and workers ran
    if not isinstance(name, str) or not _STUDY_NAME_RE.fullmatch(name):
        raise StudyError(f"name must be a non-empty identifier (letters, digits, _ and -), not {name!r}: at most "
                         f"{MAX_NAME_LENGTH} ASCII characters A-Z, a-z, 0-9, _ and -")
    pos, nonneg, posint = {"positive": True}, {"nonneg": True}, {"positive": True, "integer": True}
    model = _parse_dataclass(Model, _table(data, "model"), "model", {
        "lengthscale_fraction": pos, "alpha": pos, "sigma_sim": pos, "sigma_error": pos,
        "mean_sim": {}, "mean_error": {}, "noise_sim": pos, "noise_error": pos, "representers": posint})
    from simreal.optimizer.api import HYPERPARAMETER_MODES, MAX_REPRESENTERS  # the optimizer's, not copies

    if model.representers < 2:  # p_min over fewer than two points is no distribution (optimizer/api.py)
        raise StudyError(f"model.representers must be ≥ 2, not {model.representers}")
    if model.representers > MAX_REPRESENTERS:  # else the first decision takes minutes or all the memory
        raise StudyError(f"model.representers must be ≤ {MAX_REPRESENTERS}, not {model.representers}: p_min's "
                         "cost grows as its cube (400 take ≈ 30 s per decision, 800 ran out of memory)")
    if model.hyperparameters not in HYPERPARAMETER_MODES:
        raise StudyError(f"model.hyperparameters must be one of {', '.join(map(repr, HYPERPARAMETER_MODES))}, "
                         f"not {model.hyperparameters!r}")
    termination = _parse_dataclass(Termination, _table(data, "termination"), "termination", {
        "velocity": pos, "threshold": nonneg, "min_iterations": {"nonneg": True, "integer": True},
        "max_iterations": posint, "min_real_trials": {"nonneg": True, "integer": True}})
    if not termination.velocity < 1:
        raise StudyError(f"termination.velocity must be in (0, 1), not {termination.velocity}")
    if termination.min_iterations > termination.max_iterations:
        # a short run (--set termination.max_iterations=12 on a study with min_iterations = 20): the floor is the
        # whole run, as for min_real_trials below; refused, every shipped study needed a second --set
        termination = dataclasses.replace(termination, min_iterations=termination.max_iterations)
    budget = _parse_dataclass(Budget, _table(data, "budget"), "budget", {
        "max_sim_trials": {"nonneg": True, "integer": True}, "max_real_trials": {"nonneg": True, "integer": True},
        "max_cost": pos})
    # a floor out of the robot's reach (a short run: --set termination.max_iterations=8) is capped, not refused
    reach = min(termination.max_iterations, budget.max_real_trials if budget.max_real_trials is not None else math.inf)
    if termination.min_real_trials > reach:
        termination = dataclasses.replace(termination, min_real_trials=int(reach))
    safety = _table(data, "safety")
    _check_keys(safety, {"max_fall_probability", "max_real_cost", "confidence", "safe_start", "step",
                         "anchor_margin", "recommend_fall_cost", "check"}, "safety.")
    max_fall = _number(safety.get("max_fall_probability", 0.2), "safety.max_fall_probability", nonneg=True)
    if max_fall > 1:
        raise StudyError(f"safety.max_fall_probability must be in [0, 1], not {max_fall}")
    bounds = _parse_bounds(data)
    task = _parse_task(data, bounds)
    safe_limit = safety.get("max_real_cost")
    if safe_limit is not None:
        safe_limit = _number(safe_limit, "safety.max_real_cost")
    confidence = _number(safety.get("confidence", 3.0), "safety.confidence", nonneg=True)
    safe_start = _parse_safe_start(safety.get("safe_start"), bounds, safe_limit)
    safe_step = safety.get("step")
    if safe_step is not None:
        if safe_limit is None:
            raise StudyError("safety.step needs safety.max_real_cost (the safe set's J_safe)")
        safe_step = _number(safe_step, "safety.step", positive=True)
    anchor_margin = safety.get("anchor_margin")
    if anchor_margin is not None:
        if safe_step is None:
            raise StudyError("safety.anchor_margin needs safety.step (it limits where the step is taken from)")
        anchor_margin = _number(anchor_margin, "safety.anchor_margin", nonneg=True)
    fall_cost = safety.get("recommend_fall_cost")
    if fall_cost is not None:
        fall_cost = _number(fall_cost, "safety.recommend_fall_cost", positive=True)
    check = _parse_safety_check(safety.get("check"), task)
    schedule = _table(data, "schedule")
    _check_keys(schedule, {"sim_slots_extra"}, "schedule.")
    extra = _number(schedule.get("sim_slots_extra", 0), "schedule.sim_slots_extra", nonneg=True, integer=True)
    description = data.get("description", "")
    if not isinstance(description, str):
        raise StudyError("description must be a string")
    return Study(name=name, task=task, bounds=bounds,
                 fidelities=_parse_fidelities(data), model=model, termination=termination, budget=budget,
                 max_fall_probability=max_fall, safe_cost_limit=safe_limit, safe_confidence=confidence,
                 safe_start=safe_start, safe_step=safe_step, safe_anchor_margin=anchor_margin,
                 recommend_fall_cost=fall_cost, safety_check=check, sim_slots_extra=extra,
                 description=description, source=text)


def _parse_safety_check(table: Any, task: dict[str, Any]) -> SafetyCheck | None:
    """[safety.check]: repeats ≥ 1, 0 ≤ max_falls < repeats, sim = changes a SimConfig accepts; gait only."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise StudyError("[safety.check] must be a table")
    if task.get("kind") != "gait":
        raise StudyError("safety.check simulates walks: it needs task.kind = 'gait'")
    _check_keys(table, {"repeats", "max_falls", "sim", "fall_evidence"}, "safety.check.")
    repeats = int(_number(table.get("repeats", 8), "safety.check.repeats", positive=True, integer=True))
    max_falls = int(_number(table.get("max_falls", 0), "safety.check.max_falls", nonneg=True, integer=True))
    if max_falls >= repeats:
        raise StudyError(f"safety.check.max_falls ({max_falls}) must be below safety.check.repeats ({repeats}): "
                         "otherwise nothing is ever refused")
    sim = table.get("sim", {})
    if not isinstance(sim, dict):
        raise StudyError("safety.check.sim must be a table {SimConfig field = value, ...}")
    from simreal.workers.sim.model import RobotModelConfig
    from simreal.workers.sim.pybullet_plant import SimConfig  # PyBullet is a dependency; imported on use
    from simreal.workers.sim.safety_check import pessimistic_config

    _check_keys(sim, {f.name for f in dataclasses.fields(SimConfig)}, "safety.check.sim.")
    for key, value in sim.items():  # SimConfig checks each field's type, sign and finiteness
        try:
            pessimistic_config({key: value})
        except (TypeError, ValueError) as exc:
            raise StudyError(_named(f"safety.check.sim.{key}", key, exc)) from None
    try:
        config = pessimistic_config(sim)
    except (TypeError, ValueError) as exc:
        raise StudyError(f"safety.check.sim: {exc}") from None
    kinds = RobotModelConfig().masses  # the check's plant scales the default model's links (PyBulletPlant)
    unknown = sorted(set(config.mass_scale) - set(kinds))
    if unknown:
        raise StudyError(f"safety.check.sim.mass_scale: unknown link kind {unknown[0]!r}; known: "
                         f"{', '.join(sorted(kinds))}")
    evidence = table.get("fall_evidence", True)
    if not isinstance(evidence, bool):
        raise StudyError(f"safety.check.fall_evidence must be true or false, not {evidence!r}")
    return SafetyCheck(repeats, max_falls, dict(sim), evidence)


def _parse_safe_start(table: Any, bounds: dict[str, tuple[float, float]], limit: float | None) -> dict | None:
    """safety.safe_start: one value per parameter, inside the bounds; only with max_real_cost."""
    if table is None:
        return None
    if not isinstance(table, dict):
        raise StudyError("safety.safe_start must be a table {NAME = value, ...}")
    if limit is None:
        raise StudyError("safety.safe_start needs safety.max_real_cost (the safe set's J_safe)")
    _check_keys(table, set(bounds), "safety.safe_start.")
    missing = [n for n in bounds if n not in table]
    if missing:
        raise StudyError(f"safety.safe_start needs a value for {', '.join(missing)}")
    out = {}
    for n, (lo, hi) in bounds.items():
        v = _number(table[n], f"safety.safe_start.{n}")
        if not lo <= v <= hi:
            raise StudyError(f"safety.safe_start.{n} = {v} is outside the bounds [{lo}, {hi}]")
        out[n] = v
    return out


def shipped_studies() -> list[str]:
    """Names of the studies that ship with simreal."""
    return sorted(p.name[:-5] for p in resources.files("simreal.studies").iterdir() if p.name.endswith(".toml"))


def load_study(name_or_path: str | Path, overrides: dict[str, Any] | None = None) -> Study:
    """Load a study by path (anything with a / or ending in .toml) or by the name of a shipped study."""
    text_name = str(name_or_path)
    path = Path(text_name)
    if text_name.endswith(".toml") or "/" in text_name or path.exists():
        if not path.is_file():
            raise StudyError(f"no study file at {path}")
        return parse_study(path.read_text(), str(path), overrides)
    resource = resources.files("simreal.studies") / f"{text_name}.toml"
    if not resource.is_file():
        raise StudyError(f"unknown study {text_name!r}: shipped studies are {', '.join(shipped_studies())};"
                         " or give a path to a .toml file")
    return parse_study(resource.read_text(), f"{text_name}.toml", overrides)
