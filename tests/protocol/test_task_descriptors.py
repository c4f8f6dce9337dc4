"""Task descriptors (protocol/tasks.py): what a study's task needs, and the strict `tasks` field of a pull."""
from __future__ import annotations

import pytest

from simreal.protocol.messages import REQUESTS, ProtocolError, decode_request, request, validate
from simreal.protocol.tasks import MAX_TASKS, can_run, function_task, task_descriptor


@pytest.mark.parametrize("task, descriptor", [
    ({"kind": "gait", "scenario": "flat"}, "gait"),
    ({"scenario": "flat"}, "gait"),  # an older spec without a kind
    ({"kind": "function", "function": "forrester"}, "function:forrester"),
    ({"function": "branin"}, "function:branin"),
    ({}, None),  # names no kind: any worker may take it
    ({"kind": "function"}, "function"),  # a kind no worker lists: only a pull without a list takes it
    ({"kind": "swim"}, "swim"),
])
def test_a_study_task_has_one_descriptor(task, descriptor):
    assert task_descriptor(task) == descriptor


def test_a_worker_runs_its_descriptors_and_tasks_of_no_kind():
    assert function_task("forrester") == "function:forrester"
    assert can_run(["gait"], "gait") and can_run(["gait"], None) and can_run(None, "function:forrester")
    assert not can_run(["gait"], "function:forrester") and not can_run(["function:forrester"], "function:branin")


def test_next_and_hello_take_an_optional_list_of_descriptors():
    body = decode_request("next", request("next", worker="w", fidelity="sim", tasks=["gait", "function:x.1", "gait"]))
    assert body["tasks"] == ["gait", "function:x.1"]  # duplicates dropped, order kept
    assert decode_request("next", request("next", worker="w", fidelity="sim"))["tasks"] is None  # older clients
    hello = validate(REQUESTS["hello"], {"v": 1, "worker": "w", "fidelity": "real", "tasks": ["gait"]}, "hello")
    assert hello["tasks"] == ["gait"]


@pytest.mark.parametrize("tasks, message", [
    ("gait", r"next\.tasks: expected a list of task descriptors, got str"),
    ({"gait": 1}, r"expected a list of task descriptors, got dict"),
    ([], r"expected 1 to 16 task descriptors, got 0"),
    (["gait"] * (MAX_TASKS + 1), r"expected 1 to 16 task descriptors, got 17"),
    ([1], r"next\.tasks\[0\]: 1 is not a task descriptor"),
    (["gait", "Gait"], r"next\.tasks\[1\]: 'Gait' is not a task descriptor"),
    (["gait\n"], r"is not a task descriptor"),
    (["function:"], r"is not a task descriptor"),
    (["function:a/b"], r"is not a task descriptor"),
    ([f"function:{'f' * 65}"], r"is not a task descriptor"),
    ([None], r"is not a task descriptor"),
])
def test_malformed_task_lists_are_refused_with_the_field_named(tasks, message):
    with pytest.raises(ProtocolError, match=message):
        validate(REQUESTS["next"], {"v": 1, "worker": "w", "fidelity": "sim", "tasks": tasks}, "next")
