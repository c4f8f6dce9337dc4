"""The wire messages: msgpack maps with a schema version, and their strict validation. No I/O.

Every message is a map `{"v": SCHEMA_VERSION, field: value, ...}`. A request's type is the `<op>` of
its key expression (`simreal/rpc/<op>`, see `keys.py`); its fields are given by `REQUESTS[op]`.
Validation refuses, with a message that names the field: payloads over `MAX_PAYLOAD` (1 MiB), bytes
that are not msgpack, a map missing a required field or carrying an unknown one, a wrong schema
version, wrong types, values out of range, non-finite floats (a NaN cost would poison the GP), and
free-form maps (`meta`, a study spec's task and notes) that are not plain JSON data of sane depth and
size: the broker stores them as JSON in its ledger, so what `json.dumps` cannot write is refused here.

Message types (the design's "one trial's way"):
    submit      trial request      study, fidelity, params, repeats, seed, priority, trial_id, meta
    next        pull               worker, fidelity, wait, tasks  -> reply {"assignment": ASSIGNMENT | None}
    heartbeat   heartbeat/progress worker, fidelity, trial_id, attempt, progress, message
    result      result             worker, trial_id, attempt, cost, costs, fell, components, duration
    failure     failure            worker, trial_id, attempt, reason, interrupted
    release     hand back unstarted worker, trial_id, attempt, reason -> reply {"recorded", "state"}
    hello       worker hello       worker, fidelity, host, pid, tasks, message (why it does not pull yet)
plus the operator's and optimizer's requests (create_study, get, wait, trials, finished, status,
retry, abandon). Replies are `{"v", "ok": True, ...}` or `{"v", "ok": False, "code", "error"}`.
`tasks` (optional) lists the task descriptors the worker can run (`tasks.py`: "gait", "function:forrester"):
the broker hands it only trials of those (and of studies whose task names no kind); without it, any trial.
"""
from __future__ import annotations

import json
import math
import re
from typing import Any, Callable

import msgpack

from simreal.protocol.keys import NAME_RE
from simreal.protocol.tasks import MAX_TASKS, TASK_RE

SCHEMA_VERSION = 1
MAX_PAYLOAD = 1 << 20  # bytes
FIDELITIES = ("sim", "real")
STATES = ("queued", "running", "done", "failed", "interrupted", "abandoned")
FINISHED_STATES = frozenset({"done", "failed", "interrupted", "abandoned"})
PARAM_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_.]{0,63}\Z")  # \Z: `$` would take a final newline
MAX_PARAMS = 64
MAX_COSTS = 100_000
# A trial's cost, at most in magnitude: the optimizer's GP (σ of order the costs' spread) is told it as it is, and
# a cost of ±1e300 overflows its posterior to inf. No cost of a real task comes near; a larger one is a bug.
MAX_ABS_COST = 1e15
# Free-form maps: levels of maps and lists (the map's own counted), values in all, and size as JSON
MAX_DEPTH = 32
MAX_VALUES = 10_000
MAX_JSON_BYTES = 64 * 1024
# A trial's record as msgpack, at most: it must go out whole in a reply (`get`, `wait`, a page of `trials` or
# `finished`) under MAX_PAYLOAD, with room left for what the broker adds later (lost attempts, their reasons).
# Each field has its own limit, but together (100 000 costs, 64 KiB of meta, failure reasons) they exceed it.
MAX_RECORD = MAX_PAYLOAD - 64 * 1024


class ProtocolError(ValueError):
    """A message that does not follow the protocol; the text says what is wrong."""


Check = Callable[[str, Any], Any]  # (field path, value) -> normalised value, or raise ProtocolError
REQUIRED = object()


def _type_name(value: Any) -> str:
    return type(value).__name__


def name(path: str, value: Any) -> str:
    if not isinstance(value, str) or not NAME_RE.match(value):
        raise ProtocolError(f"{path}: expected a name of 1-128 letters, digits, '_', '.', '-', got {value!r:.80}")
    return value


def text(limit: int) -> Check:
    def check(path: str, value: Any) -> str:
        if not isinstance(value, str):
            raise ProtocolError(f"{path}: expected a string, got {_type_name(value)}")
        if len(value) > limit:
            raise ProtocolError(f"{path}: string of {len(value)} characters exceeds {limit}")
        return value
    return check


def one_of(options: tuple[str, ...]) -> Check:
    def check(path: str, value: Any) -> str:
        if value not in options or not isinstance(value, str):
            raise ProtocolError(f"{path}: expected one of {', '.join(options)}, got {value!r:.80}")
        return value
    return check


def integer(lo: int, hi: int) -> Check:
    def check(path: str, value: Any) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            raise ProtocolError(f"{path}: expected an integer, got {_type_name(value)}")
        if not lo <= value <= hi:
            raise ProtocolError(f"{path}: {value} is outside [{lo}, {hi}]")
        return value
    return check


def number(lo: float = -math.inf, hi: float = math.inf) -> Check:
    def check(path: str, value: Any) -> float:
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ProtocolError(f"{path}: expected a number, got {_type_name(value)}")
        value = float(value)
        if not math.isfinite(value):
            raise ProtocolError(f"{path}: {value} is not finite")
        if not lo <= value <= hi:
            raise ProtocolError(f"{path}: {_short(value)} is outside [{_short(lo)}, {_short(hi)}]")
        return value
    return check


def _short(value: float) -> str:
    """1e+15 rather than 1000000000000000.0, but every digit where %g would round some away."""
    text = f"{value:g}"
    return text if float(text) == value else repr(value)


def boolean(path: str, value: Any) -> bool:
    if not isinstance(value, bool):
        raise ProtocolError(f"{path}: expected true or false, got {_type_name(value)}")
    return value


def optional(check: Check) -> Check:
    def inner(path: str, value: Any) -> Any:
        return None if value is None else check(path, value)
    return inner


def task_list(path: str, value: Any) -> list[str]:
    """A worker's task descriptors: 1 to MAX_TASKS of them, each like "gait" or "function:forrester"."""
    if not isinstance(value, list):
        raise ProtocolError(f"{path}: expected a list of task descriptors, got {_type_name(value)}")
    if not 1 <= len(value) <= MAX_TASKS:  # an empty list would match no trial: leave the field out for any
        raise ProtocolError(f"{path}: expected 1 to {MAX_TASKS} task descriptors, got {len(value)}")
    for i, item in enumerate(value):
        if not isinstance(item, str) or not TASK_RE.match(item):
            raise ProtocolError(f"{path}[{i}]: {item!r:.80} is not a task descriptor "
                                f"(e.g. 'gait' or 'function:forrester')")
    return list(dict.fromkeys(value))  # duplicates dropped, order kept


def float_map(path: str, value: Any) -> dict[str, float]:
    """A map of parameter (or cost component) names to finite floats."""
    if not isinstance(value, dict):
        raise ProtocolError(f"{path}: expected a map, got {_type_name(value)}")
    if len(value) > MAX_PARAMS:
        raise ProtocolError(f"{path}: {len(value)} entries exceed {MAX_PARAMS}")
    out = {}
    for key, item in value.items():
        if not isinstance(key, str) or not PARAM_RE.match(key):
            raise ProtocolError(f"{path}: {key!r:.80} is not a valid name "
                                f"(a letter or '_', then up to 63 of [A-Za-z0-9_.])")
        out[key] = number()(f"{path}.{key}", item)
    return out


def cost_list(path: str, value: Any) -> list[float]:
    """A trial's per-repeat costs: finite, within ±MAX_ABS_COST."""
    if not isinstance(value, list):
        raise ProtocolError(f"{path}: expected a list, got {_type_name(value)}")
    if len(value) > MAX_COSTS:
        raise ProtocolError(f"{path}: {len(value)} entries exceed {MAX_COSTS}")
    check = number(-MAX_ABS_COST, MAX_ABS_COST)
    return [check(f"{path}[{i}]", item) for i, item in enumerate(value)]


def _json_data(path: str, value: Any, depth: int, budget: list[int]) -> None:
    """Raise unless `value` is JSON data that the ledger's json.dumps writes and json.loads reads back.

    msgpack also decodes bytes, ext types (Timestamp), bytes keys in nested maps and ~1000 levels of
    nesting; json.dumps raises TypeError or RecursionError on those. Non-finite floats are kept:
    Python's json writes and reads NaN and Infinity, and the optimizer's decision notes may carry them."""
    budget[0] -= 1
    if budget[0] < 0:
        raise ProtocolError(f"{path}: more than {MAX_VALUES} values")
    if value is None or isinstance(value, (str, bool, int, float)):
        return
    if not (isinstance(value, dict) or type(value) in (list, tuple)):  # msgpack's ExtType is a namedtuple
        raise ProtocolError(f"{path}: expected JSON data (str, number, bool, nil, list, map), "
                            f"got {_type_name(value)}")
    if depth >= MAX_DEPTH:
        raise ProtocolError(f"{path}: nested deeper than {MAX_DEPTH} levels")
    if isinstance(value, dict):
        for key, item in value.items():
            if not isinstance(key, str):
                raise ProtocolError(f"{path}: key {key!r:.40} is not a string")
            _json_data(f"{path}.{key[:40]}", item, depth + 1, budget)
    else:
        for i, item in enumerate(value):
            _json_data(f"{path}[{i}]", item, depth + 1, budget)


def any_map(path: str, value: Any) -> dict:
    """A free-form map: plain JSON data (str keys at every level), at most MAX_DEPTH deep and
    MAX_JSON_BYTES as JSON, so that the ledger can store it and replies that carry it stay small."""
    if not isinstance(value, dict):
        raise ProtocolError(f"{path}: expected a map with string keys, got {_type_name(value)}")
    _json_data(path, value, 0, [MAX_VALUES])
    size = len(json.dumps(value))
    if size > MAX_JSON_BYTES:
        raise ProtocolError(f"{path}: {size} bytes as JSON exceed the {MAX_JSON_BYTES}-byte limit")
    return value


def study_spec(path: str, value: Any) -> dict:
    """{"bounds": {name: [lo, hi]}, "task": {...}, free-form metadata...} with finite lo < hi."""
    spec = dict(any_map(path, value))
    bounds = spec.get("bounds")
    if not isinstance(bounds, dict) or not bounds:
        raise ProtocolError(f"{path}.bounds: expected a non-empty map of name to [lo, hi]")
    if len(bounds) > MAX_PARAMS:
        raise ProtocolError(f"{path}.bounds: {len(bounds)} parameters exceed {MAX_PARAMS}")
    clean = {}
    for key, pair in bounds.items():
        if not isinstance(key, str) or not PARAM_RE.match(key):
            raise ProtocolError(f"{path}.bounds: {key!r:.80} is not a valid parameter name")
        if not isinstance(pair, (list, tuple)) or len(pair) != 2:
            raise ProtocolError(f"{path}.bounds.{key}: expected [lo, hi], got {pair!r:.80}")
        lo, hi = (number()(f"{path}.bounds.{key}", x) for x in pair)
        if not lo < hi:
            raise ProtocolError(f"{path}.bounds.{key}: lower bound {lo} is not below upper bound {hi}")
        clean[key] = [lo, hi]
    spec["bounds"] = clean
    spec["task"] = any_map(f"{path}.task", spec.get("task", {}))
    return spec


_WORKER = {"worker": (name, REQUIRED)}
_ATTEMPT = integer(1, 1_000_000)
REQUESTS: dict[str, dict[str, tuple[Check, Any]]] = {
    "create_study": {"study": (name, REQUIRED), "spec": (study_spec, REQUIRED)},
    "submit": {
        "study": (name, REQUIRED), "fidelity": (one_of(FIDELITIES), REQUIRED),
        "params": (float_map, REQUIRED), "repeats": (integer(1, 100_000), 1),
        "seed": (integer(0, 2**63 - 1), 0), "priority": (integer(-(2**31), 2**31 - 1), 0),
        "trial_id": (name, REQUIRED), "meta": (any_map, {}),
    },
    "hello": {**_WORKER, "fidelity": (one_of(FIDELITIES), REQUIRED),
              "host": (optional(text(256)), None), "pid": (optional(integer(0, 2**31)), None),
              "tasks": (optional(task_list), None), "message": (optional(text(256)), None)},
    "next": {**_WORKER, "fidelity": (one_of(FIDELITIES), REQUIRED), "wait": (number(0.0, 30.0), 0.0),
             "tasks": (optional(task_list), None)},
    "heartbeat": {
        **_WORKER, "fidelity": (one_of(FIDELITIES), REQUIRED), "trial_id": (name, REQUIRED),
        "attempt": (_ATTEMPT, REQUIRED), "progress": (number(0.0, 1.0), 0.0),
        "message": (optional(text(1000)), None),
    },
    "result": {
        **_WORKER, "trial_id": (name, REQUIRED), "attempt": (_ATTEMPT, REQUIRED),
        "cost": (number(-MAX_ABS_COST, MAX_ABS_COST), REQUIRED), "costs": (cost_list, REQUIRED),
        "fell": (boolean, False), "components": (float_map, {}), "duration": (number(0.0), 0.0),
    },
    "failure": {
        **_WORKER, "trial_id": (name, REQUIRED), "attempt": (_ATTEMPT, REQUIRED),
        "reason": (text(10_000), REQUIRED), "interrupted": (boolean, False),
    },
    # an attempt the worker hands back without having started it (it was asked to stop during its pull)
    "release": {**_WORKER, "trial_id": (name, REQUIRED), "attempt": (_ATTEMPT, REQUIRED),
                "reason": (text(1000), REQUIRED)},
    "get": {"trial_id": (name, REQUIRED)},
    "wait": {"trial_id": (name, REQUIRED), "wait": (number(0.0, 30.0), 0.0)},
    "trials": {"study": (optional(name), None), "state": (optional(one_of(STATES)), None),
               "after": (integer(0, 2**63 - 1), 0), "limit": (integer(1, 1000), 500)},
    "finished": {"study": (name, REQUIRED), "after": (integer(0, 2**63 - 1), 0),
                 "since": (optional(number()), None), "wait": (number(0.0, 30.0), 0.0)},
    "status": {},
    "retry": {"trial_id": (name, REQUIRED)},
    "abandon": {"trial_id": (name, REQUIRED), "reason": (optional(text(1000)), None)},
}
OPS = frozenset(REQUESTS)

# What a worker receives from `next`, checked by the worker before it runs anything.
ASSIGNMENT: dict[str, tuple[Check, Any]] = {
    "trial_id": (name, REQUIRED), "study": (name, REQUIRED), "fidelity": (one_of(FIDELITIES), REQUIRED),
    "attempt": (_ATTEMPT, REQUIRED), "params": (float_map, REQUIRED), "bounds": (any_map, REQUIRED),
    "repeats": (integer(1, 100_000), REQUIRED), "seed": (integer(0, 2**63 - 1), REQUIRED),
    "task": (any_map, REQUIRED), "lease": (number(0.0), REQUIRED),
}


def validate(fields: dict[str, tuple[Check, Any]], message: Any, what: str) -> dict:
    """Check `message` (a decoded map) against `fields`; return it normalised with defaults filled."""
    if not isinstance(message, dict):
        raise ProtocolError(f"{what}: expected a map, got {_type_name(message)}")
    version = message.get("v", None)
    if version != SCHEMA_VERSION:
        raise ProtocolError(f"{what}: schema version {version!r:.40} is not supported (expected {SCHEMA_VERSION})")
    unknown = sorted(str(k) for k in message if k != "v" and k not in fields)
    if unknown:
        raise ProtocolError(f"{what}: unknown field(s) {', '.join(unknown)[:200]}")
    out: dict[str, Any] = {}
    for field, (check, default) in fields.items():
        if field in message:
            out[field] = check(f"{what}.{field}", message[field])
        elif default is REQUIRED:
            raise ProtocolError(f"{what}: missing required field {field!r}")
        else:
            out[field] = default
    return out


def packed_size(value: Any) -> int:
    """Bytes of `value` as msgpack, as `encode` writes it."""
    return len(msgpack.packb(value, use_bin_type=True))


def encode(message: dict) -> bytes:
    """msgpack bytes of `message` with the schema version set."""
    data = msgpack.packb({"v": SCHEMA_VERSION, **message}, use_bin_type=True)
    if len(data) > MAX_PAYLOAD:
        raise ProtocolError(f"message of {len(data)} bytes exceeds the {MAX_PAYLOAD}-byte limit")
    return data


def decode(data: bytes) -> Any:
    """The object in msgpack `data`; refuses oversized payloads before parsing them."""
    if len(data) > MAX_PAYLOAD:
        raise ProtocolError(f"payload of {len(data)} bytes exceeds the {MAX_PAYLOAD}-byte limit")
    try:
        return msgpack.unpackb(data, raw=False, strict_map_key=True, use_list=True)
    except (ValueError, TypeError, msgpack.UnpackException) as exc:
        raise ProtocolError(f"payload is not valid msgpack ({type(exc).__name__}: {exc})") from None


def decode_request(op: str, data: bytes) -> dict:
    """Decode and validate the request `op`; raise ProtocolError saying what is wrong."""
    if op not in REQUESTS:
        raise ProtocolError(f"unknown request {op!r:.80}; known: {', '.join(sorted(OPS))}")
    return validate(REQUESTS[op], decode(data), op)


def request(op: str, **fields: Any) -> bytes:
    """Encode a request, validating it first so that a bad one fails at its sender."""
    message = validate(REQUESTS[op], {"v": SCHEMA_VERSION, **fields}, op)
    return encode(message)


def ok(**fields: Any) -> bytes:
    return encode({"ok": True, **fields})


def error(code: str, text_: str) -> bytes:
    return encode({"ok": False, "code": code, "error": text_})


def decode_reply(data: bytes) -> dict:
    """A broker reply as a map with `ok` (and `code`, `error` when not ok)."""
    reply = decode(data)
    if not isinstance(reply, dict) or reply.get("v") != SCHEMA_VERSION or not isinstance(reply.get("ok"), bool):
        raise ProtocolError(f"reply is not a simreal v{SCHEMA_VERSION} reply: {reply!r:.120}")
    return reply
