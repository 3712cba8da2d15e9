"""Byte-stream framing for serial links: the CCSDS attached sync marker and a resyncing decoder.

On a byte stream (RS-422, a pty) each packet is preceded by the 32-bit attached sync marker
0x1ACFFC1D (CCSDS 131.0-B-3 §9.3). ``StreamDecoder`` finds markers, checks the candidate's length
against its type (``expected_packet_length``), then its CRC and its fields (``decode_packet``).
On any failure it resumes the search one byte after the failed marker, never after the length
the bad packet claimed, so a corrupted packet cannot swallow the good one that follows it.

Hand-written because no maintained Python package frames CCSDS packets on a byte stream with
resynchronisation; the marker search itself is ``bytearray.find`` (C speed).

Assumptions and limitations: a corrupted marker loses that packet (there is no
marker-error-tolerant correlation); the decoder keeps at most one maximum-length packet of
unconsumed bytes after a marker, plus three bytes that could begin the next marker.
"""

from __future__ import annotations

from dataclasses import dataclass

from dpu_interfaces.protocol.crc import crc16_ccitt
from dpu_interfaces.protocol.errors import ProtocolError
from dpu_interfaces.protocol.packet import DecodedPacket, decode_packet, expected_packet_length

__all__ = ["ASM", "DecoderStats", "StreamDecoder", "frame"]

ASM = bytes.fromhex("1ACFFC1D")  # CCSDS attached sync marker
_ASM_LEN = len(ASM)


def frame(packet: bytes) -> bytes:
    """The bytes put on a serial line for one packet: sync marker + packet."""
    return ASM + packet


@dataclass(slots=True)
class DecoderStats:
    """Running counts of what the decoder saw (mutable: it is a counter, not a message)."""

    packets: int = 0  # packets accepted
    length_errors: int = 0  # markers followed by an impossible header/length
    crc_errors: int = 0  # candidates whose CRC-16 did not match
    field_errors: int = 0  # CRC-valid candidates whose fields did not decode
    bytes_discarded: int = 0  # bytes skipped while searching for a marker

    @property
    def corrupt(self) -> int:
        """Candidates rejected for any reason."""
        return self.length_errors + self.crc_errors + self.field_errors


class StreamDecoder:
    """Feed bytes in any chunking; get back every intact packet, in order.

    >>> dec = StreamDecoder()
    >>> from dpu_interfaces.protocol.messages import Ping
    >>> from dpu_interfaces.protocol.packet import encode_packet
    >>> pkt = frame(encode_packet(Ping(token=1, t_sent_ns=2), seq_count=0))
    >>> [p.message for p in dec.feed(b"garbage" + pkt[:5]) + dec.feed(pkt[5:])]
    [Ping(token=1, t_sent_ns=2)]
    """

    def __init__(self) -> None:
        self._buf = bytearray()
        self.stats = DecoderStats()

    def reset(self) -> None:
        """Forget buffered bytes (e.g. after a reconnect); the counts are kept."""
        self._buf.clear()

    @property
    def buffered(self) -> int:
        """Bytes held while waiting for the rest of a candidate packet."""
        return len(self._buf)

    def feed(self, data: bytes | bytearray | memoryview) -> list[DecodedPacket]:
        """Append ``data`` and return the packets completed by it."""
        buf = self._buf
        buf += data
        out: list[DecodedPacket] = []
        stats = self.stats
        pos = 0
        while True:
            i = buf.find(ASM, pos)
            if i < 0:
                # Keep a tail that may be the start of a marker split across two feeds.
                keep = max(pos, len(buf) - (_ASM_LEN - 1))
                stats.bytes_discarded += keep - pos
                del buf[:keep]
                return out
            stats.bytes_discarded += i - pos
            start = i + _ASM_LEN
            need = expected_packet_length(buf, start)
            if need == 0 or (need > 0 and start + need > len(buf)):
                del buf[:i]
                return out
            if need < 0:
                stats.length_errors += 1
                pos = i + 1
                continue
            candidate = bytes(buf[start : start + need])
            if crc16_ccitt(candidate) != 0:  # CRC over data + its own CRC leaves residue 0
                stats.crc_errors += 1
                pos = i + 1
                continue
            try:
                decoded = decode_packet(candidate)
            except ProtocolError:
                stats.field_errors += 1
                pos = i + 1
                continue
            stats.packets += 1
            out.append(decoded)
            pos = start + need
