"""Every Zenoh key expression simreal uses, in one place.

    simreal/rpc/<op>                    the broker's queryable; <op> names the request (see `OPS`)
    simreal/alive/<fidelity>/<worker>   a worker's liveliness token
    simreal/finished/<study>/<trial>    published by the broker when a trial reaches a final state

The broker answers every request on `simreal/rpc/*`; workers *pull* from it (REFERENCE.md §9: shared
keys do not balance load across queryables, so the broker must be the only replier and lease the work).
"""
from __future__ import annotations

import re

PREFIX = "simreal"
RPC_ALL = f"{PREFIX}/rpc/*"
ALIVE_ALL = f"{PREFIX}/alive/**"
FINISHED_ALL = f"{PREFIX}/finished/**"

# Names that become one chunk of a key expression: no '/', wildcards ('*', '$'), '#' or '?'. `\Z`, not `$`:
# `$` also matches before a final newline, which let "t1\n" through as a name of its own.
NAME_RE = re.compile(r"^[A-Za-z0-9_.\-]{1,128}\Z")


def check_name(kind: str, value: object) -> str:
    """Return `value` if it is a usable name (study, worker, trial id), else raise ValueError."""
    if not isinstance(value, str) or not NAME_RE.match(value):
        raise ValueError(
            f"{kind} must be 1-128 characters of letters, digits, '_', '.' or '-', got {value!r}"
        )
    return value


def rpc(op: str) -> str:
    return f"{PREFIX}/rpc/{op}"


def op_of(key: str) -> str:
    """The request name of an RPC key expression ('' when the key is not an RPC key)."""
    head, _, op = str(key).rpartition("/")
    return op if head == f"{PREFIX}/rpc" else ""


def alive(fidelity: str, worker: str) -> str:
    return f"{PREFIX}/alive/{fidelity}/{check_name('worker', worker)}"


def parse_alive(key: str) -> tuple[str, str] | None:
    """(fidelity, worker) of a liveliness key, or None for a key that is not one."""
    parts = str(key).split("/")
    if len(parts) != 4 or parts[0] != PREFIX or parts[1] != "alive":
        return None
    return parts[2], parts[3]


def finished(study: str, trial_id: str) -> str:
    return f"{PREFIX}/finished/{study}/{trial_id}"
