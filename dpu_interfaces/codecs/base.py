"""The codec seam: messages ↔ bytes, apart from the transport that carries the bytes.

A ``Codec`` turns one message into one packet (``encode``), one whole packet back into a
message (``decode``: for datagram transports such as CAN ISO-TP), and makes a resyncing
decoder for byte streams (``stream_decoder``: serial), which finds packets in any chunking of
the stream, drops garbage and damaged packets, and never stalls on a partial one for longer
than its inter-byte time-out. ``frame`` is what goes on a byte stream for one packet.

A link (``dpu_interfaces.links``) is given a codec and only moves bytes. A lab's DPU that
speaks its own format gets a codec in the lab's own package, registered by entry point
(``dpu_interfaces/PROTOCOL.md``, "Writing an adapter for your DPU").

Assumptions and limitations: one codec instance per link end (a stream decoder holds state;
``encode``/``decode`` must not); ``seq_count`` is the link's own packet count modulo
``seq_modulo``; a codec whose format has no count or address returns None in those fields
of ``Received``.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from typing import ClassVar, Protocol

from dpu_interfaces.protocol.framing import ASM
from dpu_interfaces.protocol.messages import Message
from dpu_interfaces.protocol.packet import APID_DPU
from dpu_interfaces.protocol.received import Received

__all__ = ["Codec", "DecoderCounts", "StreamDecoding"]


class DecoderCounts(Protocol):
    """What a link copies from its stream decoder's counts."""

    @property
    def corrupt(self) -> int: ...  # candidates rejected (garbage, CRC, length, stale)

    foreign_apid: int  # packets for another address, skipped
    idle_packets: int  # idle/fill packets, skipped


class StreamDecoding(Protocol):
    """A resyncing stream decoder (``dpu_interfaces.protocol.StreamDecoder`` is one)."""

    stats: DecoderCounts

    @property
    def buffered(self) -> int: ...  # bytes held for an incomplete packet

    @property
    def expires_at_s(self) -> float | None: ...  # when the waiting partial goes stale

    def feed(
        self, data: bytes | bytearray | memoryview, now_s: float | None = None
    ) -> list[Received]: ...

    def reset(self) -> None: ...


class Codec(ABC):
    """Messages ↔ packets for one peer (``apid``)."""

    name: ClassVar[str]  # the registry name (``dpu.codec``)
    seq_modulo: ClassVar[int] = 1 << 14  # the packet count's range (CCSDS: 14 bits)
    max_packet_len: ClassVar[int]  # [bytes] the longest packet this codec makes

    def __init__(self, apid: int = APID_DPU) -> None:
        self.apid = apid

    @abstractmethod
    def encode(self, message: Message, seq_count: int) -> bytes:
        """One packet holding ``message`` (no stream framing); ``ProtocolError`` if it cannot."""

    @abstractmethod
    def decode(self, packet: bytes | bytearray) -> Received:
        """Check and decode one whole packet; ``ProtocolError`` (with the offset) if bad."""

    @abstractmethod
    def stream_decoder(
        self, inter_byte_timeout_s: float | None = None, byte_time_s: float = 0.0
    ) -> StreamDecoding:
        """A fresh resyncing decoder for a byte stream of ``frame``d packets."""

    def frame(self, packet: bytes) -> bytes:
        """The bytes put on a byte stream for one packet: the CCSDS sync marker + packet."""
        return ASM + packet

    def __repr__(self) -> str:
        return f"{type(self).__name__}(apid=0x{self.apid:03X})"
