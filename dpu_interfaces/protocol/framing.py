"""Byte-stream framing for serial links: the CCSDS attached sync marker and a resyncing decoder.

On a byte stream (RS-422, a pty) each packet is preceded by the 32-bit attached sync marker
0x1ACFFC1D (CCSDS 131.0-B-3 §9.3). ``StreamDecoder`` finds markers, checks the candidate's length
against its type (``expected_packet_length``), then its CRC and its fields (``decode_packet``).
On any failure it resumes the search one byte after the failed marker, never after the length
the bad packet claimed, so a corrupted packet cannot swallow the good one that follows it.

A partial packet never stalls the stream: with ``inter_byte_timeout_s`` set, a candidate goes
stale when no byte has come for that time after the moment its missing bytes would have come:
its deadline is the arrival of the read that first held it + the time-out + the bytes still
missing × ``byte_time_s`` (the bytes already read are taken to have come at the line rate
before that read). At the deadline (``now >= expires_at_s``), unless the bytes fed since
complete it (a reader that was itself away loses nothing), it is dropped and the search
resumes one byte after its marker in the same ``feed``, so a good packet already buffered
behind it comes out at once — a truncated packet costs at most one time-out plus one packet
time, not the ~2 kB of later traffic that its header claimed. Later bytes do not move the
deadline: slow traffic behind a stale header would else wait for the whole claimed length.
A header that claims more than ``MAX_PACKET_LEN`` is refused from its six bytes. Packets of
another APID (and idle packets, APID 0x7FF) are counted apart and skipped, never handed on.

The decoder is not tied to one packet layout: a codec whose packets are CCSDS space packets
behind the same marker, with a CRC-16-CCITT trailer (``ccsds``, ``pus``), hands it its own
``expected_length`` and ``decode`` (``dpu_interfaces/codecs/``).

Hand-written because no maintained Python package frames CCSDS packets on a byte stream with
resynchronisation; the marker search itself is ``bytearray.find`` (C speed).

Assumptions and limitations: a corrupted marker loses that packet (there is no
marker-error-tolerant correlation); the decoder keeps at most one maximum-length packet of
unconsumed bytes after a marker, plus three bytes that could begin the next marker.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass

from dpu_interfaces.protocol.crc import crc16_ccitt
from dpu_interfaces.protocol.errors import ProtocolError
from dpu_interfaces.protocol.packet import (
    APID_DPU,
    APID_IDLE,
    FOREIGN_APID,
    decode_packet,
    expected_packet_length,
    parse_primary_header,
)
from dpu_interfaces.protocol.received import Received

# (buffer, start, apid) → the packet's total length, 0 = need more, -1 = bad, FOREIGN_APID
ExpectedLength = Callable[[bytes | bytearray, int, int], int]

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
    stale_partials: int = 0  # candidates dropped after the inter-byte time-out
    foreign_apid: int = 0  # well-formed headers of another APID, skipped
    idle_packets: int = 0  # idle packets (APID 0x7FF), skipped

    @property
    def corrupt(self) -> int:
        """Candidates rejected for any reason."""
        return self.length_errors + self.crc_errors + self.field_errors + self.stale_partials


class StreamDecoder:
    """Feed bytes in any chunking; get back every intact packet, in order.

    >>> dec = StreamDecoder()
    >>> from dpu_interfaces.protocol.messages import Ping
    >>> from dpu_interfaces.protocol.packet import encode_packet
    >>> pkt = frame(encode_packet(Ping(token=1, t_sent_ns=2), seq_count=0))
    >>> [p.message for p in dec.feed(b"garbage" + pkt[:5]) + dec.feed(pkt[5:])]
    [Ping(token=1, t_sent_ns=2)]
    """

    def __init__(
        self,
        inter_byte_timeout_s: float | None = None,
        byte_time_s: float = 0.0,
        apid: int = APID_DPU,
        expected_length: ExpectedLength = expected_packet_length,
        decode: Callable[[bytes], Received] = decode_packet,
    ) -> None:
        if inter_byte_timeout_s is not None and not inter_byte_timeout_s > 0.0:
            raise ValueError(f"inter_byte_timeout_s must be > 0 s, got {inter_byte_timeout_s!r}")
        if not byte_time_s >= 0.0:
            raise ValueError(f"byte_time_s must be >= 0 s, got {byte_time_s!r}")
        self._buf = bytearray()
        self.stats = DecoderStats()
        self.inter_byte_timeout_s = inter_byte_timeout_s
        self.byte_time_s = byte_time_s
        self.apid = apid
        self._expected_length, self._decode = expected_length, decode
        self._wait_since: float | None = None  # when the candidate at buf[0] began to wait
        self._wait_need = 0  # its claimed length [bytes]

    def reset(self) -> None:
        """Forget buffered bytes (e.g. after a reconnect); the counts are kept."""
        self._buf.clear()
        self._wait_since = None

    def _stale(self, now_s: float) -> bool:
        expires = self.expires_at_s
        return expires is not None and now_s >= expires  # at the deadline: no extra poll

    @property
    def expires_at_s(self) -> float | None:
        """When (monotonic s) the partial packet now waiting goes stale (a feed at or after
        it drops it), or None if none waits or there is no time-out. A reader sizes its next
        read's time-out to it, so the stale packet is dropped, and the packets buffered
        behind it delivered, on time rather than at the reader's next poll."""
        if self._wait_since is None or self.inter_byte_timeout_s is None:
            return None
        return self._wait_since + self.inter_byte_timeout_s + self._wait_need * self.byte_time_s

    @property
    def buffered(self) -> int:
        """Bytes held while waiting for the rest of a candidate packet."""
        return len(self._buf)

    def feed(
        self, data: bytes | bytearray | memoryview, now_s: float | None = None
    ) -> list[Received]:
        """Append ``data`` and return the packets completed by it.

        ``now_s`` (monotonic seconds; default ``time.monotonic()``) drives the inter-byte
        time-out: feed ``b""`` while waiting so a stale partial packet is dropped on time.
        """
        now = time.monotonic() if now_s is None else now_s
        buf = self._buf
        buf += data
        out: list[Received] = []
        stats = self.stats
        pos = 0
        stale = self._stale(now)  # judged only if the new bytes do not complete it
        waiting = self._wait_since
        self._wait_since = None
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
            need = self._expected_length(buf, start, self.apid)
            if need == 0 or (need > 0 and start + need > len(buf)):
                same = i == 0 and waiting is not None
                if same and stale:
                    # Still incomplete after its time-out: drop it, search on from marker + 1.
                    stats.stale_partials += 1
                    waiting = None
                    pos = i + 1
                    continue
                # The same candidate keeps its start time. A new one's marker is dated back
                # from now by the bytes already behind it (they took that long on the line),
                # so its deadline is: no byte for the time-out after the rest would have come.
                # Never moved by later bytes: slow traffic behind a stale header would else
                # keep it waiting for its whole claimed length (the stall of #16).
                self._wait_since = (
                    waiting if same else now - (len(buf) - start) * self.byte_time_s
                )
                self._wait_need = max(need, 0)
                del buf[:i]
                return out
            waiting = None
            if need == FOREIGN_APID:
                if parse_primary_header(buf, start).apid == APID_IDLE:
                    stats.idle_packets += 1
                else:
                    stats.foreign_apid += 1
                pos = i + 1
                continue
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
                decoded = self._decode(candidate)
            except ProtocolError:
                stats.field_errors += 1
                pos = i + 1
                continue
            stats.packets += 1
            out.append(decoded)
            pos = start + need
