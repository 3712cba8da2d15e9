"""DPU wire protocol: message types, CCSDS packets with CRC-16, and serial framing.

The facade of ``dpu_interfaces.protocol``; the byte tables are in ``dpu_interfaces/PROTOCOL.md``.

Assumptions and limitations: see the modules ``messages``, ``packet`` and ``framing``. The
CCSDS packet layout here is the ``ccsds`` codec's; other codecs are in ``dpu_interfaces.codecs``.
"""

from dpu_interfaces.protocol.crc import CRC16_CHECK_VALUE, crc16_ccitt
from dpu_interfaces.protocol.errors import (
    DpuInterfaceError,
    LinkError,
    LinkInitializationError,
    LinkOperationError,
    LinkTimeoutError,
    ProtocolError,
)
from dpu_interfaces.protocol.framing import ASM, DecoderStats, StreamDecoder, frame
from dpu_interfaces.protocol.messages import (
    MAX_BODY_LEN,
    MAX_LOCKED_STARS,
    MAX_NSOS,
    MESSAGE_TYPES,
    CommandError,
    DpuMode,
    DpuState,
    DpuStatus,
    ErrorCode,
    ExposureMode,
    LockedStar,
    LockState,
    Message,
    Nso,
    Ping,
    Pong,
    SetExposureMode,
    SetMode,
    SetRoi,
    Telecommand,
    Telemetry,
    TimeSync,
    TriggerExposure,
)
from dpu_interfaces.protocol.packet import (
    APID_DPU,
    APID_IDLE,
    MAX_PACKET_LEN,
    PROTOCOL_VERSION,
    SEQ_COUNT_MODULO,
    DecodedPacket,
    decode_packet,
    encode_packet,
    expected_packet_length,
)
from dpu_interfaces.protocol.received import Received

__all__ = [
    "APID_DPU",
    "APID_IDLE",
    "ASM",
    "CRC16_CHECK_VALUE",
    "MAX_BODY_LEN",
    "MAX_LOCKED_STARS",
    "MAX_NSOS",
    "MAX_PACKET_LEN",
    "MESSAGE_TYPES",
    "PROTOCOL_VERSION",
    "SEQ_COUNT_MODULO",
    "DecodedPacket",
    "CommandError",
    "DecoderStats",
    "DpuInterfaceError",
    "DpuMode",
    "DpuState",
    "DpuStatus",
    "ErrorCode",
    "ExposureMode",
    "LinkError",
    "LinkInitializationError",
    "LinkOperationError",
    "LinkTimeoutError",
    "LockState",
    "LockedStar",
    "Message",
    "Nso",
    "Ping",
    "Pong",
    "ProtocolError",
    "Received",
    "SetExposureMode",
    "SetMode",
    "SetRoi",
    "StreamDecoder",
    "Telecommand",
    "Telemetry",
    "TimeSync",
    "TriggerExposure",
    "crc16_ccitt",
    "decode_packet",
    "encode_packet",
    "expected_packet_length",
    "frame",
]
