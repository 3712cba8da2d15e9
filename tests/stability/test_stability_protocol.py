"""Stability suite — the wire protocol on truncated and oversized packets. Property tests of
random corruption are tests/test_protocol_framing.py's; here the two length faults directly:
every truncation of a valid packet and the packet with extra bytes are refused with a
ProtocolError (a sentence naming the length), and the stream decoder keeps the next packet.
"""

from __future__ import annotations

import pytest

from dpu_interfaces.protocol.errors import ProtocolError
from dpu_interfaces.protocol.framing import StreamDecoder, frame
from dpu_interfaces.protocol.messages import Ping
from dpu_interfaces.protocol.packet import decode_packet, encode_packet


def _packet(seq: int = 1) -> bytes:
    return encode_packet(Ping(token=7, t_sent_ns=123), seq)


def test_every_truncation_is_refused() -> None:
    """Validation Test Description: each prefix of a valid packet (0 .. n−1 bytes) raises
    ProtocolError; the whole packet decodes (reference: the encoder's own bytes)."""
    pkt = _packet()
    assert decode_packet(pkt).seq_count == 1
    for n in range(len(pkt)):
        with pytest.raises(ProtocolError):
            decode_packet(pkt[:n])


@pytest.mark.parametrize("extra", [1, 2, 1000, 70000])
def test_oversized_packet_is_refused(extra: int) -> None:
    """Validation Test Description: a valid packet with 1, 2, 1000 or 70 000 extra bytes
    (beyond the 16-bit data length) raises ProtocolError."""
    with pytest.raises(ProtocolError):
        decode_packet(_packet() + bytes(extra))


def test_stream_recovers_after_truncated_packet() -> None:
    """Validation Test Description: a framed packet cut short, followed by a whole one, gives
    exactly the whole one back from the stream decoder."""
    cut = frame(_packet(1))[:-3]
    whole = frame(_packet(2))
    got = StreamDecoder().feed(cut + whole)
    assert [p.seq_count for p in got] == [2]
