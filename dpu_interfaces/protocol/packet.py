"""CCSDS Space Packets carrying the DPU messages: encode a message, decode and check a packet.

A packet is the 6-byte CCSDS primary header (CCSDS 133.0-B-2 §4.1.3: version 0, type TM/TC,
no secondary header, APID, sequence flags 0b11 "unsegmented", 14-bit sequence count, data
length − 1), then the data field: protocol version (u8), message type id (u8), the message
body (big-endian, ``messages.py``), and the CRC-16-CCITT of everything before it (u16, ``crc.py``).
The header is packed and parsed by ``spacepackets.ccsds.SpacePacketHeader``, in one place
(``parse_primary_header``) that both the whole-packet check and the stream decoder's early
length check use.

Assumptions and limitations: one APID (``APID_DPU``) for both directions; the packet type bit
tells telemetry from telecommand. A packet of another protocol version is refused rather than
guessed at. ``expected_packet_length`` lets a stream decoder refuse a bad length before it has
the whole packet, without decoding anything else; it tells a packet of another APID (or an
idle packet, APID 0x7FF) apart from a corrupt one, so a receiver can count and skip it.
"""

from __future__ import annotations

import struct

from spacepackets.ccsds.spacepacket import PacketType, SequenceFlags, SpacePacketHeader

from dpu_interfaces.protocol import messages as m
from dpu_interfaces.protocol.crc import crc16_ccitt
from dpu_interfaces.protocol.errors import ProtocolError
from dpu_interfaces.protocol.received import Received

__all__ = [
    "APID_DPU",
    "APID_IDLE",
    "FOREIGN_APID",
    "HEADER_LEN",
    "MAX_PACKET_LEN",
    "MIN_PACKET_LEN",
    "PROTOCOL_VERSION",
    "SEQ_COUNT_MODULO",
    "DecodedPacket",
    "body_length_at",
    "check_space_packet",
    "decode_packet",
    "encode_packet",
    "expected_packet_length",
    "parse_primary_header",
]

PROTOCOL_VERSION = 1
APID_DPU = 0x0D0
APID_IDLE = 0x7FF  # CCSDS 133.0-B-2 §4.1.3.3.4.4: idle packets
FOREIGN_APID = -2  # expected_packet_length's answer for a header of another APID
HEADER_LEN = 6
_PREFIX_LEN = HEADER_LEN + 2  # header + protocol version + type id
_CRC_LEN = 2
SEQ_COUNT_MODULO = 1 << 14
_CRC = struct.Struct(">H")

_TYPES: dict[int, type] = {cls.TYPE_ID: cls for cls in m.MESSAGE_TYPES}
_FIXED_BODY_LEN: dict[int, int] = {
    cls.TYPE_ID: cls.FORMAT.size for cls in m.MESSAGE_TYPES if cls is not m.Telemetry
}
_TM_COUNTS_AT = m.Telemetry.FIXED.size - 2  # n_stars, n_nsos bytes, from the body's start

MIN_PACKET_LEN = _PREFIX_LEN + min(_FIXED_BODY_LEN.values()) + _CRC_LEN
MAX_PACKET_LEN = _PREFIX_LEN + m.MAX_BODY_LEN + _CRC_LEN

DecodedPacket = Received  # the name this module used before codecs (#20); same fields


def body_length_at(cls: type, buf: bytes | bytearray, body_start: int) -> int:
    """Body length of a ``cls`` message whose body starts at ``buf[body_start]``: 0 while
    more bytes are needed to tell (a telemetry body's list counts), -1 if the counts are
    impossible. Shared by every codec that carries the message bodies unchanged."""
    if cls is not m.Telemetry:
        return cls.FORMAT.size
    if len(buf) < body_start + _TM_COUNTS_AT + 2:
        return 0
    n_s, n_n = buf[body_start + _TM_COUNTS_AT], buf[body_start + _TM_COUNTS_AT + 1]
    if n_s > m.MAX_LOCKED_STARS or n_n > m.MAX_NSOS:
        return -1
    return m.Telemetry.body_length(n_s, n_n)


def encode_packet(message: m.Message, seq_count: int, apid: int = APID_DPU) -> bytes:
    """Bytes of one CCSDS packet (no sync marker) holding ``message``.

    >>> encode_packet(m.Ping(token=7, t_sent_ns=0), seq_count=1).hex()
    '10d0c001000f0185000000070000000000000000921f'
    """
    if type(message) not in _TYPES.values():
        raise ProtocolError(
            f"encode_packet expects one of {sorted(c.__name__ for c in _TYPES.values())}, "
            f"got {type(message).__name__}"
        )
    if not 0 <= seq_count < SEQ_COUNT_MODULO:
        raise ProtocolError(f"seq_count must be in [0, {SEQ_COUNT_MODULO}), got {seq_count}")
    data = bytes((PROTOCOL_VERSION, message.TYPE_ID)) + message.to_body()
    header = SpacePacketHeader(
        packet_type=PacketType.TC if message.IS_TELECOMMAND else PacketType.TM,
        apid=apid,
        seq_count=seq_count,
        data_len=len(data) + _CRC_LEN - 1,
        seq_flags=SequenceFlags.UNSEGMENTED,
    )
    without_crc = bytes(header.pack()) + data
    return without_crc + _CRC.pack(crc16_ccitt(without_crc))


def parse_primary_header(buf: bytes | bytearray, start: int = 0) -> SpacePacketHeader:
    """The CCSDS primary header at ``buf[start:start + 6]`` (the one header parser)."""
    return SpacePacketHeader.unpack(bytes(buf[start : start + HEADER_LEN]))


def expected_packet_length(
    buf: bytes | bytearray, start: int = 0, apid: int = APID_DPU
) -> int:
    """Total length a packet starting at ``buf[start]`` must have, from its first bytes.

    Returns 0 when more bytes are needed to tell, ``FOREIGN_APID`` (-2) for a well-formed
    header of another APID (idle packets included), -1 when the bytes cannot start a valid
    packet (header version/flags, a length above ``MAX_PACKET_LEN`` — refused from the six
    header bytes alone, protocol version, unknown type, or a data length that disagrees with
    the type and list counts). Pure and cheap: this is what lets a stream decoder drop a bad
    length at once instead of waiting for bytes that belong to the next packet.
    """
    avail = len(buf) - start
    if avail < HEADER_LEN:
        return 0
    header = parse_primary_header(buf, start)
    if (
        header.ccsds_version != 0
        or header.sec_header_flag
        or header.seq_flags != SequenceFlags.UNSEGMENTED
    ):
        return -1
    if header.apid != apid:
        return FOREIGN_APID
    declared = header.packet_len
    if not MIN_PACKET_LEN <= declared <= MAX_PACKET_LEN:
        return -1
    if avail < _PREFIX_LEN:
        return 0
    if buf[start + HEADER_LEN] != PROTOCOL_VERSION:
        return -1
    cls = _TYPES.get(buf[start + HEADER_LEN + 1])
    if cls is None or cls.IS_TELECOMMAND != (header.packet_type == PacketType.TC):
        return -1
    body = body_length_at(cls, buf, start + _PREFIX_LEN)
    if body <= 0:
        return body
    expected = _PREFIX_LEN + body + _CRC_LEN
    return expected if declared == expected else -1


def check_space_packet(
    packet: bytes, min_len: int, sec_header: bool = False
) -> SpacePacketHeader:
    """The checks of a whole CCSDS space packet with a CRC-16-CCITT trailer that every codec
    of such packets makes (``ccsds``: no secondary header; ``pus``: one): length against the
    header's, the CRC, version 0, the secondary header flag, sequence flags 0b11. Returns the
    header; raises ``ProtocolError`` with the offending byte's offset."""
    if len(packet) < min_len:
        raise ProtocolError(
            f"A packet is at least {min_len} bytes, got {len(packet)}: {packet.hex()}",
            offset=len(packet),
        )
    header = parse_primary_header(packet)
    if header.packet_len != len(packet):
        raise ProtocolError(
            f"The header's data length says the packet is {header.packet_len} bytes, "
            f"got {len(packet)}",
            offset=4,
        )
    crc = crc16_ccitt(packet[:-_CRC_LEN])
    (crc_rx,) = _CRC.unpack_from(packet, len(packet) - _CRC_LEN)
    if crc != crc_rx:
        raise ProtocolError(
            f"CRC-16 mismatch: computed 0x{crc:04X}, the packet carries 0x{crc_rx:04X}",
            offset=len(packet) - _CRC_LEN,
        )
    if header.ccsds_version != 0 or bool(header.sec_header_flag) != sec_header:
        raise ProtocolError(
            f"Expected CCSDS version 0 and secondary header flag {int(sec_header)}, got "
            f"version {header.ccsds_version} and flag {int(header.sec_header_flag)}",
            offset=0,
        )
    if header.seq_flags != SequenceFlags.UNSEGMENTED:
        raise ProtocolError(
            f"Expected sequence flags 0b11 (unsegmented), got {int(header.seq_flags):#04b}",
            offset=2,
        )
    return header


def decode_packet(packet: bytes | bytearray) -> Received:
    """Check and decode one whole packet (header to CRC, no sync marker)."""
    packet = bytes(packet)
    header = check_space_packet(packet, MIN_PACKET_LEN)
    version, type_id = packet[HEADER_LEN], packet[HEADER_LEN + 1]
    if version != PROTOCOL_VERSION:
        raise ProtocolError(
            f"Expected protocol version {PROTOCOL_VERSION}, got {version}", offset=HEADER_LEN
        )
    cls = _TYPES.get(type_id)
    if cls is None:
        known = ", ".join(f"0x{t:02X}" for t in sorted(_TYPES))
        raise ProtocolError(
            f"Unknown message type 0x{type_id:02X} (known: {known})", offset=HEADER_LEN + 1
        )
    is_tc = header.packet_type == PacketType.TC
    if cls.IS_TELECOMMAND != is_tc:
        raise ProtocolError(
            f"{cls.__name__} must travel as {'TC' if cls.IS_TELECOMMAND else 'TM'}, "
            f"the header says {'TC' if is_tc else 'TM'}",
            offset=0,
        )
    try:
        message = cls.from_body(packet[_PREFIX_LEN:-_CRC_LEN])
    except ProtocolError as err:
        raise ProtocolError(f"{cls.__name__} body is invalid: {err}", offset=_PREFIX_LEN) from err
    return Received(message=message, seq_count=header.seq_count, apid=header.apid, raw=packet)
