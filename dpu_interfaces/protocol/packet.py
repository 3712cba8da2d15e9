"""CCSDS Space Packets carrying the DPU messages: encode a message, decode and check a packet.

A packet is the 6-byte CCSDS primary header (CCSDS 133.0-B-2 §4.1.3: version 0, type TM/TC,
no secondary header, APID, sequence flags 0b11 "unsegmented", 14-bit sequence count, data
length − 1), then the data field: protocol version (u8), message type id (u8), the message
body (big-endian, ``messages.py``), and the CRC-16-CCITT of everything before it (u16, ``crc.py``).
The header is packed and parsed by ``spacepackets.ccsds.SpacePacketHeader``.

Assumptions and limitations: one APID (``APID_DPU``) for both directions; the packet type bit
tells telemetry from telecommand. A packet of another protocol version is refused rather than
guessed at. ``expected_packet_length`` lets a stream decoder refuse a bad length before it has
the whole packet, without decoding anything else.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

from spacepackets.ccsds.spacepacket import PacketType, SequenceFlags, SpacePacketHeader

from dpu_interfaces.protocol.crc import crc16_ccitt
from dpu_interfaces.protocol.errors import ProtocolError
from dpu_interfaces.protocol.messages import (
    MAX_LOCKED_STARS,
    MAX_NSOS,
    Message,
    Ping,
    Pong,
    SetExposureMode,
    SetMode,
    SetRoi,
    Telemetry,
    TimeSync,
    TriggerExposure,
)

__all__ = [
    "APID_DPU",
    "HEADER_LEN",
    "MAX_PACKET_LEN",
    "MIN_PACKET_LEN",
    "PROTOCOL_VERSION",
    "SEQ_COUNT_MODULO",
    "DecodedPacket",
    "decode_packet",
    "encode_packet",
    "expected_packet_length",
]

PROTOCOL_VERSION = 1
APID_DPU = 0x0D0
HEADER_LEN = 6
_PREFIX_LEN = HEADER_LEN + 2  # header + protocol version + type id
_CRC_LEN = 2
SEQ_COUNT_MODULO = 1 << 14
_TYPE_BIT = 0x10  # packet type bit in header byte 0 (1 = TC)
_VERSION_SECHDR_MASK = 0xE8  # version (3 bits) and secondary-header flag must be 0
_SEQ_FLAGS_UNSEGMENTED = 0xC0  # top two bits of header byte 2
_HEADER = struct.Struct(">HHH")
_CRC = struct.Struct(">H")

_TYPES: dict[int, type] = {
    cls.TYPE_ID: cls
    for cls in (Telemetry, Pong, SetMode, SetExposureMode, SetRoi, TriggerExposure, Ping, TimeSync)
}
_FIXED_BODY_LEN: dict[int, int] = {
    cls.TYPE_ID: cls.FORMAT.size
    for cls in (Pong, SetMode, SetExposureMode, SetRoi, TriggerExposure, Ping, TimeSync)
}
_TM_COUNTS_OFFSET = _PREFIX_LEN + Telemetry.FIXED.size - 2  # n_stars, n_nsos bytes

MIN_PACKET_LEN = _PREFIX_LEN + min(_FIXED_BODY_LEN.values()) + _CRC_LEN
MAX_PACKET_LEN = _PREFIX_LEN + Telemetry.body_length(MAX_LOCKED_STARS, MAX_NSOS) + _CRC_LEN


@dataclass(frozen=True, slots=True)
class DecodedPacket:
    """A packet that passed the CRC and decoded: the message and its header fields."""

    message: Message
    seq_count: int  # [-] 14-bit CCSDS source sequence count
    apid: int
    raw: bytes  # the whole packet, header to CRC


def encode_packet(message: Message, seq_count: int, apid: int = APID_DPU) -> bytes:
    """Bytes of one CCSDS packet (no sync marker) holding ``message``.

    >>> encode_packet(Ping(token=7, t_sent_ns=0), seq_count=1).hex()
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


def expected_packet_length(buf: bytes | bytearray, start: int = 0) -> int:
    """Total length a packet starting at ``buf[start]`` must have, from its first bytes.

    Returns 0 when more bytes are needed to tell, -1 when the bytes cannot start a valid packet
    (header version/flags, protocol version, unknown type, or a data length that disagrees with
    the type and list counts). Pure and cheap: this is what lets a stream decoder drop a bad
    length at once instead of waiting for bytes that belong to the next packet.
    """
    avail = len(buf) - start
    if avail < _PREFIX_LEN:
        return 0
    b0 = buf[start]
    if b0 & _VERSION_SECHDR_MASK or (buf[start + 2] & 0xC0) != _SEQ_FLAGS_UNSEGMENTED:
        return -1
    if buf[start + HEADER_LEN] != PROTOCOL_VERSION:
        return -1
    type_id = buf[start + HEADER_LEN + 1]
    is_tc = bool(b0 & _TYPE_BIT)
    declared = HEADER_LEN + ((buf[start + 4] << 8) | buf[start + 5]) + 1
    if type_id == Telemetry.TYPE_ID:
        if is_tc:
            return -1
        if avail < _TM_COUNTS_OFFSET + 2:
            return 0
        n_s = buf[start + _TM_COUNTS_OFFSET]
        n_n = buf[start + _TM_COUNTS_OFFSET + 1]
        if n_s > MAX_LOCKED_STARS or n_n > MAX_NSOS:
            return -1
        body = Telemetry.body_length(n_s, n_n)
    else:
        body = _FIXED_BODY_LEN.get(type_id, -1)
        if body < 0 or _TYPES[type_id].IS_TELECOMMAND != is_tc:
            return -1
    expected = _PREFIX_LEN + body + _CRC_LEN
    return expected if declared == expected else -1


def decode_packet(packet: bytes | bytearray) -> DecodedPacket:
    """Check and decode one whole packet (header to CRC, no sync marker)."""
    packet = bytes(packet)
    if len(packet) < MIN_PACKET_LEN:
        raise ProtocolError(
            f"A packet is at least {MIN_PACKET_LEN} bytes, got {len(packet)}: {packet.hex()}",
            offset=len(packet),
        )
    header = SpacePacketHeader.unpack(packet)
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
    if header.ccsds_version != 0 or header.sec_header_flag:
        raise ProtocolError(
            f"Expected CCSDS version 0 and no secondary header, got version "
            f"{header.ccsds_version} and flag {header.sec_header_flag}",
            offset=0,
        )
    if header.seq_flags != SequenceFlags.UNSEGMENTED:
        raise ProtocolError(
            f"Expected sequence flags 0b11 (unsegmented), got {int(header.seq_flags):#04b}",
            offset=2,
        )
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
    return DecodedPacket(message=message, seq_count=header.seq_count, apid=header.apid, raw=packet)
