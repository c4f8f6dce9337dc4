"""Task descriptors: the short name of what a trial needs its worker to run, in one place for both sides.

A worker's pull (`next`, and its `hello`) may list the descriptors it can run; the broker derives each trial's
from its study's spec task and hands the worker only trials whose descriptor is in its list:

    gait                a walking task (a PyBullet sim worker, the robot worker)
    function:<name>     a test function (a function worker of that function)

A task that names no kind (no `kind`, `scenario` or `function`: older specs, tests) has no descriptor, and any
worker may take its trials, as every worker took every trial before descriptors; so does a pull without a list.
A kind no worker knows is its own descriptor: only a pull without a list takes it, none that would fail it.
"""
from __future__ import annotations

import re
from typing import Any, Iterable

GAIT = "gait"
MAX_TASKS = 16  # descriptors in one pull
# a kind, then for a function its name; \Z, not $: `$` would take a final newline
TASK_RE = re.compile(r"^[a-z][a-z0-9_]{0,31}(:[A-Za-z0-9_.\-]{1,64})?\Z")


def function_task(name: str) -> str:
    return f"function:{name}"


def task_descriptor(task: dict[str, Any]) -> str | None:
    """The descriptor of a study's spec task, or None when it names no kind of task (any worker runs it)."""
    kind = task.get("kind")
    function = task.get("function")
    if kind == "gait" or (kind is None and "scenario" in task):
        return GAIT
    if kind in ("function", None) and isinstance(function, str):
        return function_task(function)
    return None if kind is None else str(kind)[:200]


def can_run(tasks: Iterable[str] | None, descriptor: str | None) -> bool:
    """Whether a worker that pulls with `tasks` (None: any) may be given a trial of `descriptor`."""
    return tasks is None or descriptor is None or descriptor in tasks
