"""Tests of dpu_interfaces.protocol.messages and packet: round trips and edge checks."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from dpu_interfaces.protocol import (
    DpuMode,
    LockedStar,
    LockState,
    Message,
    Ping,
    ProtocolError,
    SetRoi,
    Telemetry,
    decode_packet,
    encode_packet,
)
from tests.protocol_strategies import messages


@settings(deadline=None, max_examples=400)
@given(message=messages, seq=st.integers(0, 2**14 - 1))
def test_every_message_round_trips_through_bytes(message: Message, seq: int) -> None:
    """Validation Test Description: every message type (hypothesis draws all eight) encoded to
    a CCSDS packet and decoded back equals the original exactly (float32 fields are drawn
    float32-representable, so the tolerance is zero), and the sequence count survives."""
    packet = encode_packet(message, seq_count=seq)
    decoded = decode_packet(packet)
    assert decoded.message == message
    assert type(decoded.message) is type(message)
    assert decoded.seq_count == seq
    assert decoded.raw == packet


def _telemetry(**overrides: object) -> Telemetry:
    fields: dict[str, object] = dict(
        frame_id=1,
        t_mid_ns=0,
        exposure_time_us=1000,
        gain_e_per_dn=2.0,
        mode=DpuMode.TRACK,
        lock_state=LockState.FULL_LOCK,
        q_CN=(0.0, 0.0, 0.0, 1.0),
        q_valid=True,
    )
    fields.update(overrides)
    return Telemetry(**fields)  # type: ignore[arg-type]


@pytest.mark.parametrize(
    ("overrides", "fragment"),
    [
        ({"frame_id": -1}, "frame_id must be an integer in [0, 2**32)"),
        ({"frame_id": 2**32}, "frame_id must be an integer in [0, 2**32)"),
        ({"q_CN": (0.0, 0.0, 0.0, 2.0)}, "must be a unit quaternion"),
        ({"q_CN": (0.0, 0.0, 1.0)}, "must have 4 components"),
        ({"q_CN": (float("nan"), 0.0, 0.0, 1.0)}, "q_CN[0] must be a finite number"),
        ({"mode": 9}, "Telemetry.mode must be one of"),
        ({"gain_e_per_dn": -1.0}, "gain_e_per_dn must be >= 0"),
        ({"stars": (LockedStar(1, 0.0, 0.0, 1.0),) * 101}, "at most 100 stars"),
    ],
)
def test_telemetry_constructor_refuses_bad_values(overrides: dict, fragment: str) -> None:
    """Validation Test Description: the Telemetry constructor (the edge) refuses each value
    that cannot go on the wire, with a sentence naming the field and the value (checked by
    substring)."""
    with pytest.raises(ProtocolError) as info:
        _telemetry(**overrides)
    assert fragment in str(info.value)


def test_invalid_quaternion_may_be_non_unit() -> None:
    """Validation Test Description: a quaternion flagged invalid need not be unit (a DPU with
    no attitude solution sends zeros); it still round-trips exactly."""
    tm = _telemetry(q_CN=(0.0, 0.0, 0.0, 0.0), q_valid=False)
    assert decode_packet(encode_packet(tm, 0)).message == tm


def test_messages_are_frozen_and_slotted() -> None:
    """Validation Test Description: message values reject mutation and unknown attributes
    (frozen, slotted dataclasses), as Basilisk's message payload protection does."""
    ping = Ping(token=1, t_sent_ns=2)
    with pytest.raises(dataclasses.FrozenInstanceError):
        ping.token = 3  # type: ignore[misc]
    assert not hasattr(ping, "__dict__")
    with pytest.raises(ProtocolError, match="width and height must be >= 1 px"):
        SetRoi(0, 0, 0, 10)
