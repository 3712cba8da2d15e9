"""The ``ccsds`` codec (the default): the project's own CCSDS space packets.

Header, then protocol version, message type id, the big-endian message body and a
CRC-16-CCITT trailer; on a byte stream each packet follows the attached sync marker. Byte
tables in ``dpu_interfaces/PROTOCOL.md``; the code is ``dpu_interfaces.protocol.packet`` and
``framing``, unchanged, so this codec is byte-exact with the protocol before codecs (#20).

Assumptions and limitations: see ``dpu_interfaces.protocol.packet``.
"""

from __future__ import annotations

from dpu_interfaces.codecs.base import Codec
from dpu_interfaces.protocol.framing import StreamDecoder
from dpu_interfaces.protocol.messages import Message
from dpu_interfaces.protocol.packet import MAX_PACKET_LEN, decode_packet, encode_packet
from dpu_interfaces.protocol.received import Received

__all__ = ["CcsdsCodec"]


class CcsdsCodec(Codec):
    """The project's CCSDS packets (``encode_packet`` / ``decode_packet``)."""

    name = "ccsds"
    max_packet_len = MAX_PACKET_LEN

    def encode(self, message: Message, seq_count: int) -> bytes:
        return encode_packet(message, seq_count=seq_count, apid=self.apid)

    def decode(self, packet: bytes | bytearray) -> Received:
        return decode_packet(packet)

    def stream_decoder(
        self, inter_byte_timeout_s: float | None = None, byte_time_s: float = 0.0
    ) -> StreamDecoder:
        return StreamDecoder(inter_byte_timeout_s, byte_time_s, apid=self.apid)


