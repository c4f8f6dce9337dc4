"""simreal.protocol: message types, key expressions, msgpack codec and validation. No I/O."""
from simreal.protocol.messages import (
    FIDELITIES, FINISHED_STATES, MAX_PAYLOAD, SCHEMA_VERSION, STATES, ProtocolError, decode_reply,
    decode_request, encode, request,
)
from simreal.protocol.records import TrialRecord

__all__ = [
    "FIDELITIES", "FINISHED_STATES", "MAX_PAYLOAD", "SCHEMA_VERSION", "STATES", "ProtocolError",
    "TrialRecord", "decode_reply", "decode_request", "encode", "request",
]
