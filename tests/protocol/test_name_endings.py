"""Names end where they end: a final newline is no part of a name (regex `$` matches before one)."""
from __future__ import annotations

import pytest

from simreal.protocol import keys
from simreal.protocol.messages import ProtocolError, REQUESTS, validate

SUBMIT = {"v": 1, "study": "s", "fidelity": "sim", "params": {"x1": 0.5}, "trial_id": "t1"}
RESULT = {"v": 1, "worker": "w", "trial_id": "t1", "attempt": 1, "cost": 1.0, "costs": [1.0]}


@pytest.mark.parametrize("op, message, field", [
    ("submit", {**SUBMIT, "trial_id": "t1\n"}, "submit.trial_id"),
    ("submit", {**SUBMIT, "study": "s\n"}, "submit.study"),
    ("submit", {**SUBMIT, "params": {"x1\n": 0.5}}, "submit.params"),
    ("result", {**RESULT, "worker": "w\n"}, "result.worker"),
    ("result", {**RESULT, "components": {"fall\n": 1.0}}, "result.components"),
    ("create_study", {"v": 1, "study": "s", "spec": {"bounds": {"x1\n": [0, 1]}}}, "create_study.spec.bounds"),
    ("get", {"v": 1, "trial_id": "t1\n"}, "get.trial_id"),
])
def test_a_name_with_a_final_newline_is_refused(op: str, message: dict, field: str) -> None:
    with pytest.raises(ProtocolError, match=field.replace(".", r"\.")):
        validate(REQUESTS[op], message, op)
    with pytest.raises(ValueError, match="worker must be"):
        keys.alive("sim", "w\n")
    assert validate(REQUESTS["submit"], SUBMIT, "submit")["trial_id"] == "t1"  # the name without it is fine
