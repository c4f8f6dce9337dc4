"""The wire protocol: golden bytes, strict validation with errors that say what is wrong, no crash on junk."""
from __future__ import annotations

import math

import msgpack
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from simreal.protocol import keys
from simreal.protocol.messages import (
    ASSIGNMENT, MAX_PAYLOAD, REQUESTS, SCHEMA_VERSION, ProtocolError, decode_reply, decode_request, encode, request,
    validate,
)

SUBMIT = dict(study="s", fidelity="sim", params={"x1": 0.5}, repeats=1, seed=0, priority=0, trial_id="t1")


def test_golden_bytes_of_a_trial_request():
    # msgpack map, schema version first, fields in REQUESTS order: changing the wire format breaks this.
    # `meta` (an optional map, here empty: a4 6d657461 80) was added within schema version 1: requests
    # without it still decode (see test_a_request_without_meta_still_decodes).
    assert request("submit", **SUBMIT).hex() == (
        "89a17601a57374756479a173a8666964656c697479a373696da6706172616d7381a27831cb3fe0000000000000"
        "a77265706561747301a47365656400a87072696f7269747900a8747269616c5f6964a27431a46d65746180")
    assert SCHEMA_VERSION == 1


def test_a_request_round_trips_with_defaults_filled():
    data = request("submit", study="s", fidelity="real", params={"kp": 1}, trial_id="t")
    assert decode_request("submit", data) == {
        "study": "s", "fidelity": "real", "params": {"kp": 1.0}, "repeats": 1, "seed": 0, "priority": 0,
        "trial_id": "t", "meta": {}}


def test_a_request_without_meta_still_decodes():
    old = bytes.fromhex(
        "88a17601a57374756479a173a8666964656c697479a373696da6706172616d7381a27831cb3fe0000000000000"
        "a77265706561747301a47365656400a87072696f7269747900a8747269616c5f6964a27431")
    assert decode_request("submit", old)["meta"] == {}


@pytest.mark.parametrize("change, message", [
    ({"v": 2}, "schema version 2 is not supported"),
    ({"v": None}, "schema version None"),
    ({"extra": 1}, "unknown field(s) extra"),
    ({"fidelity": "hardware"}, "submit.fidelity: expected one of sim, real"),
    ({"params": {"x1": math.nan}}, "submit.params.x1: nan is not finite"),
    ({"params": {"x1": math.inf}}, "submit.params.x1: inf is not finite"),
    ({"params": {"x1": "0.5"}}, "submit.params.x1: expected a number, got str"),
    ({"params": {"1x": 0.5}}, "is not a valid name"),
    ({"params": {"x1": True}}, "expected a number, got bool"),
    ({"repeats": 0}, "submit.repeats: 0 is outside"),
    ({"repeats": 1.5}, "submit.repeats: expected an integer, got float"),
    ({"trial_id": "a/b"}, "submit.trial_id: expected a name"),
    ({"trial_id": "**"}, "submit.trial_id: expected a name"),
    ({"study": ""}, "submit.study: expected a name"),
])
def test_invalid_requests_are_refused_with_the_field_named(change, message):
    raw = msgpack.packb({"v": 1, **SUBMIT, **change})
    with pytest.raises(ProtocolError) as err:
        decode_request("submit", raw)
    assert message in str(err.value)


def test_missing_fields_and_non_maps_are_refused():
    with pytest.raises(ProtocolError, match="missing required field 'params'"):
        decode_request("submit", msgpack.packb({"v": 1, "study": "s", "fidelity": "sim", "trial_id": "t"}))
    with pytest.raises(ProtocolError, match="expected a map, got list"):
        decode_request("submit", msgpack.packb([1, 2]))
    with pytest.raises(ProtocolError, match="unknown request 'launch'"):
        decode_request("launch", msgpack.packb({"v": 1}))


def test_result_costs_must_be_finite():
    base = dict(worker="w", trial_id="t", attempt=1, cost=1.0, costs=[1.0])
    assert validate(REQUESTS["result"], {"v": 1, **base}, "result")["fell"] is False
    for bad in ({"cost": math.nan}, {"cost": -math.inf}, {"costs": [1.0, math.nan]}, {"components": {"f": math.inf}}):
        with pytest.raises(ProtocolError, match="not finite"):
            validate(REQUESTS["result"], {"v": 1, **base, **bad}, "result")
    for bad in ({"cost": 1.5e15}, {"cost": -1e300}, {"costs": [1.0, 2e15]}):
        with pytest.raises(ProtocolError, match=r"outside \[-1e\+15, 1e\+15\]"):
            validate(REQUESTS["result"], {"v": 1, **base, **bad}, "result")
    assert validate(REQUESTS["result"], {"v": 1, **base, "cost": -1e15, "costs": [1e15]}, "result")["cost"] == -1e15


def test_payloads_over_one_mebibyte_are_refused_before_parsing():
    with pytest.raises(ProtocolError, match="exceeds the 1048576-byte limit"):
        decode_request("submit", b"\x80" * (MAX_PAYLOAD + 1))
    with pytest.raises(ProtocolError, match="exceeds"):
        encode({"blob": "x" * MAX_PAYLOAD})


def test_study_specs_need_finite_ordered_bounds():
    ok = validate(REQUESTS["create_study"], {"v": 1, "study": "s", "spec": {"bounds": {"a": [0, 1]}, "note": "hi"}},
                  "create_study")
    assert ok["spec"] == {"bounds": {"a": [0.0, 1.0]}, "task": {}, "note": "hi"}
    for bounds, message in (({}, "non-empty map"), ({"a": [1, 0]}, "is not below"), ({"a": [0, math.inf]}, "finite"),
                            ({"a": [0]}, r"expected \[lo, hi\]")):
        with pytest.raises(ProtocolError, match=message):
            validate(REQUESTS["create_study"], {"v": 1, "study": "s", "spec": {"bounds": bounds}}, "create_study")


def test_assignment_schema_accepts_what_the_broker_sends():
    a = {"v": 1, "trial_id": "t", "study": "s", "fidelity": "sim", "attempt": 1, "params": {"x1": 0.1},
         "bounds": {"x1": [0.0, 1.0]}, "repeats": 2, "seed": 3, "task": {}, "lease": 3.0}
    assert validate(ASSIGNMENT, a, "assignment")["repeats"] == 2


def test_replies_must_be_simreal_replies():
    assert decode_reply(encode({"ok": True, "x": 1}))["x"] == 1
    with pytest.raises(ProtocolError):
        decode_reply(b"Timeout")


@settings(max_examples=300, deadline=None)
@given(st.binary(max_size=200))
def test_random_bytes_raise_only_protocol_errors(data):
    for op in ("submit", "result", "next"):
        try:
            decode_request(op, data)
        except ProtocolError:
            pass


@settings(max_examples=100, deadline=None)
@given(st.dictionaries(st.from_regex(r"[a-z][a-z0-9_]{0,10}", fullmatch=True),
                       st.floats(allow_nan=False, allow_infinity=False), min_size=1, max_size=8))
def test_params_round_trip_exactly(params):
    data = request("submit", study="s", fidelity="sim", params=params, trial_id="t")
    assert decode_request("submit", data)["params"] == params


def test_key_expressions():
    assert keys.rpc("next") == "simreal/rpc/next" and keys.op_of("simreal/rpc/next") == "next"
    assert keys.op_of("simreal/other/next") == ""
    assert keys.parse_alive(keys.alive("sim", "w-1")) == ("sim", "w-1")
    assert keys.parse_alive("simreal/alive/sim") is None
    with pytest.raises(ValueError, match="worker must be"):
        keys.alive("sim", "a/b")


def _submit_with_raw_meta(raw_meta: bytes) -> bytes:
    """A submit whose `meta` is the msgpack bytes `raw_meta` as given (a hostile sender need not use packb)."""
    packer = msgpack.Packer()
    fields = {"v": 1, **SUBMIT}
    pairs = b"".join(packer.pack(k) + packer.pack(v) for k, v in fields.items())
    return packer.pack_map_header(len(fields) + 1) + pairs + packer.pack("meta") + raw_meta


def _nested(depth: int) -> dict:
    value: dict = {"leaf": 1}
    for _ in range(depth - 1):
        value = {"a": value}
    return value


@pytest.mark.parametrize("raw_meta, message", [
    (msgpack.packb({"x": b"\x00"}), "submit.meta.x: expected JSON data"),
    (msgpack.packb({"t": msgpack.Timestamp(0)}), "submit.meta.t: expected JSON data (str, number, bool, nil, "
                                                 "list, map), got Timestamp"),
    (msgpack.packb({"e": msgpack.ExtType(5, b"x")}), "got ExtType"),
    (msgpack.packb({"a": [{"b": {b"k": 1}}]}), "submit.meta.a[0].b: key b'k' is not a string"),
    (b"\x81\xa1a" * 1000 + b"\xc0", "nested deeper than 32 levels"),  # msgpack decodes it, json.dumps cannot
    (msgpack.packb({"blob": "x" * 70_000}), "exceed the 65536-byte limit"),
    (msgpack.packb({"many": [0] * 20_000}), "more than 10000 values"),
], ids=["bytes", "timestamp", "ext", "nested-bytes-key", "1000-deep", "70-kB", "20000-values"])
def test_free_form_maps_must_be_plain_json_data_of_sane_size(raw_meta, message):
    with pytest.raises(ProtocolError) as err:
        decode_request("submit", _submit_with_raw_meta(raw_meta))
    assert message in str(err.value)


def test_free_form_maps_accept_json_data_and_non_finite_floats_which_the_ledger_keeps():
    meta = {"delta_h": 0.25, "gains": {"sim": 0.01, "real": None}, "free": True, "choice": "sim", "told": 3,
            "list": [1, "a", None, [2.5, {"k": False}]], "inf": math.inf, "deep": _nested(31)}
    decoded = decode_request("submit", request("submit", **SUBMIT, meta=meta))["meta"]
    assert decoded == meta
    nan = decode_request("submit", request("submit", **SUBMIT, meta={"nan": math.nan}))["meta"]["nan"]
    assert math.isnan(nan)
    with pytest.raises(ProtocolError, match="nested deeper than 32 levels"):
        request("submit", **SUBMIT, meta={"deep": _nested(32)})  # the sender checks too: 33 levels with meta's own
    with pytest.raises(ProtocolError, match="submit.meta.a: key 1 is not a string"):
        request("submit", **SUBMIT, meta={"a": {1: 2}})


@pytest.mark.parametrize("spec, message", [
    ({"bounds": {"a": [0, 1]}, "task": {"f": b"x"}}, "create_study.spec.task.f: expected JSON data"),
    ({"bounds": {"a": [0, 1]}, "note": {"when": msgpack.Timestamp(0)}}, "create_study.spec.note.when: expected"),
    ({"bounds": {"a": [0, 1]}, "note": _nested(40)}, "nested deeper than 32 levels"),
], ids=["task-bytes", "note-timestamp", "note-40-deep"])
def test_a_study_specs_free_form_fields_must_be_plain_json_data(spec, message):
    raw = msgpack.packb({"v": 1, "study": "s", "spec": spec})
    with pytest.raises(ProtocolError) as err:
        decode_request("create_study", raw)
    assert message in str(err.value)


def test_release_hands_back_an_attempt_with_a_reason():
    body = decode_request("release", request("release", worker="w", trial_id="t", attempt=2, reason="stopped"))
    assert body == {"worker": "w", "trial_id": "t", "attempt": 2, "reason": "stopped"}
    with pytest.raises(ProtocolError, match="missing required field 'reason'"):
        request("release", worker="w", trial_id="t", attempt=2)
