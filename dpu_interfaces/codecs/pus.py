"""The ``pus`` codec: the DPU messages as ECSS-E-ST-70-41C (PUS-C) telecommands and telemetry.

Each message is one CCSDS space packet with a PUS-C secondary header, built by
``spacepackets.ecss.PusTc`` / ``PusTm``, and the ECSS packet error control: CRC-16-CCITT
(poly 0x1021, init 0xFFFF; ECSS-E-ST-70-41C §7.4.3.1 / annex B) over the whole packet. The
application data (TC) or source data (TM) is the message's big-endian body as in the
``ccsds`` codec (``messages.py``), so a message means the same numbers in both codecs.

| message | PUS service, subtype | data |
|---|---|---|
| ``Ping`` | TC[17,1] are-you-alive connection test | token, t_sent_ns |
| ``Pong`` | TM[17,2] are-you-alive connection report | token, t_ping_ns, t_dpu_ns |
| ``TimeSync`` | TC[9,128] set the DPU clock (mission subtype of time management) | t_now_ns |
| ``SetMode`` … ``TriggerExposure`` | TC[128,1…4] (mission service 128: navigation DPU) | body |
| ``Telemetry`` | TM[128,129] measurement report: centroids, attitude, lock | body |
| ``DpuStatus`` | TM[3,25] housekeeping parameter report, structure id 1 (u16) | SID + body |
| ``CommandError`` | TM[1,8] failed completion of execution | request id, code, type |

TC secondary header (5 bytes): PUS version 2 and acknowledgement flags 0 (the DPU reports
failures only), service, subtype, source id (u16, 0 = the harness). TM secondary header (14
bytes): PUS version 2 and time reference status 0, service, subtype, message type counter
(u16: the packet's sequence count), destination id (u16, 0), and the time: CDS short (7
bytes: p-field 0x40, days since 1958-01-01, ms of day) from ``clock_ns`` (UTC ns since the
Unix epoch). The TM[1,8] data is the request id of the failed telecommand (packet id and
sequence control, 4 bytes, ECSS §6.1.5 / §8.1.2.2), a failure code (``ErrorCode``, u8) and
the failed message's ``TYPE_ID`` (u8) as the failure data.

Decoding is hand-written (struct offsets from the standard's tables), so the tests can check
it against ``spacepackets``' own parser rather than against itself. Assumptions and
limitations: no PUS-C spare/padding fields (none is needed for these byte-aligned fields);
the time field is informative (the DPU's clock is ``Pong.t_dpu_ns``) and is not decoded.
"""

from __future__ import annotations

import struct
import time
from collections.abc import Callable

from spacepackets.ccsds.spacepacket import PacketType, SequenceFlags
from spacepackets.ccsds.time import CdsShortTimestamp
from spacepackets.ecss import PusTc, PusTm

from dpu_interfaces.codecs.base import Codec
from dpu_interfaces.protocol import messages as m
from dpu_interfaces.protocol.errors import ProtocolError
from dpu_interfaces.protocol.framing import StreamDecoder
from dpu_interfaces.protocol.packet import (
    FOREIGN_APID,
    HEADER_LEN,
    SEQ_COUNT_MODULO,
    body_length_at,
    check_space_packet,
    parse_primary_header,
)
from dpu_interfaces.protocol.received import Received

__all__ = ["PUS_SERVICES", "PusCodec", "pus_expected_length"]

PUS_C_VERSION = 2
TC_SEC_HEADER_LEN = 5  # version/ack, service, subtype, source id (u16)
TM_TIME_LEN = 7  # CDS short
TM_SEC_HEADER_LEN = 7 + TM_TIME_LEN  # version/time ref, service, subtype, counter, dest, time
HK_STRUCTURE_ID = 1  # the DpuStatus housekeeping report's structure id
_CRC_LEN = 2
_DAY_NS = 86_400 * 10**9
_UNIX_DAYS_TO_CCSDS = 4383  # days from 1958-01-01 to 1970-01-01 (CCSDS 301.0-B-4 §3.3)

PUS_SERVICES: dict[type, tuple[int, int]] = {
    m.Ping: (17, 1),
    m.Pong: (17, 2),
    m.TimeSync: (9, 128),
    m.SetMode: (128, 1),
    m.SetExposureMode: (128, 2),
    m.SetRoi: (128, 3),
    m.TriggerExposure: (128, 4),
    m.Telemetry: (128, 129),
    m.DpuStatus: (3, 25),
    m.CommandError: (1, 8),
}
_BY_SERVICE: dict[tuple[bool, int, int], type] = {
    (cls.IS_TELECOMMAND, *st): cls for cls, st in PUS_SERVICES.items()
}
_SID = struct.Struct(">H")
_VERIFICATION = struct.Struct(">HHBB")  # request id (packet id, seq control), code, type id
_SEC_LEN = {True: TC_SEC_HEADER_LEN, False: TM_SEC_HEADER_LEN}


def _fixed_len(cls: type) -> int:
    if cls is m.CommandError:
        return _VERIFICATION.size
    return cls.FORMAT.size + (_SID.size if cls is m.DpuStatus else 0)


_LENGTHS = [
    HEADER_LEN + _SEC_LEN[cls.IS_TELECOMMAND] + _fixed_len(cls) + _CRC_LEN
    for cls in PUS_SERVICES if cls is not m.Telemetry
]
MIN_PACKET_LEN = min(_LENGTHS)
MAX_PACKET_LEN = HEADER_LEN + TM_SEC_HEADER_LEN + m.MAX_BODY_LEN + _CRC_LEN


def _data_len(cls: type, buf: bytes | bytearray, data_start: int) -> int:
    """Length of ``cls``'s data field at ``buf[data_start]``: 0 = need more, -1 = bad."""
    return body_length_at(cls, buf, data_start) if cls is m.Telemetry else _fixed_len(cls)


def pus_expected_length(buf: bytes | bytearray, start: int = 0, apid: int = 0) -> int:
    """Total length the PUS packet at ``buf[start]`` must have (as
    ``packet.expected_packet_length``: 0 = more bytes needed, -1 = cannot be a valid packet,
    ``FOREIGN_APID`` = a well-formed header of another APID, idle packets included)."""
    avail = len(buf) - start
    if avail < HEADER_LEN:
        return 0
    header = parse_primary_header(buf, start)
    if header.ccsds_version != 0 or header.seq_flags != SequenceFlags.UNSEGMENTED:
        return -1
    if header.apid != apid:
        return FOREIGN_APID
    if not header.sec_header_flag or not MIN_PACKET_LEN <= header.packet_len <= MAX_PACKET_LEN:
        return -1
    if avail < HEADER_LEN + 3:
        return 0
    is_tc = header.packet_type == PacketType.TC
    if buf[start + HEADER_LEN] >> 4 != PUS_C_VERSION:
        return -1
    cls = _BY_SERVICE.get((is_tc, buf[start + HEADER_LEN + 1], buf[start + HEADER_LEN + 2]))
    if cls is None:
        return -1
    prefix = HEADER_LEN + _SEC_LEN[is_tc]
    data = _data_len(cls, buf, start + prefix)
    if data <= 0:
        return data
    expected = prefix + data + _CRC_LEN
    return expected if header.packet_len == expected else -1


def _pack_data(message: m.Message, apid: int) -> bytes:
    if isinstance(message, m.CommandError):
        packet_id = (1 << 12) | (1 << 11) | apid  # version 0, type TC, secondary header
        seq_ctrl = (int(SequenceFlags.UNSEGMENTED) << 14) | message.rejected_seq_count
        return _VERIFICATION.pack(packet_id, seq_ctrl, int(message.code), message.rejected_type)
    body = message.to_body()
    return _SID.pack(HK_STRUCTURE_ID) + body if isinstance(message, m.DpuStatus) else body


def _unpack_data(cls: type, data: bytes) -> m.Message:
    if cls is m.CommandError:
        if len(data) != _VERIFICATION.size:
            raise ProtocolError(f"TM[1,8] data must be {_VERIFICATION.size} bytes, got {len(data)}")
        _, seq_ctrl, code, type_id = _VERIFICATION.unpack(data)
        return m.CommandError(seq_ctrl & (SEQ_COUNT_MODULO - 1), type_id, code)
    if cls is m.DpuStatus:
        (sid,) = _SID.unpack_from(data)
        if sid != HK_STRUCTURE_ID:
            raise ProtocolError(f"TM[3,25] structure id must be {HK_STRUCTURE_ID}, got {sid}")
        data = data[_SID.size :]
    return cls.from_body(data)


def cds_short(t_unix_ns: int) -> bytes:
    """CDS short time code (7 bytes) of a UTC time in ns since the Unix epoch."""
    days, ns_of_day = divmod(t_unix_ns, _DAY_NS)
    return CdsShortTimestamp(days + _UNIX_DAYS_TO_CCSDS, ns_of_day // 10**6).pack()


class PusCodec(Codec):
    """The DPU messages as PUS-C packets (see the module's table)."""

    name = "pus"
    max_packet_len = MAX_PACKET_LEN

    def __init__(self, apid: int = 0x0D0, clock_ns: Callable[[], int] = time.time_ns) -> None:
        super().__init__(apid)
        self._clock_ns = clock_ns

    def encode(self, message: m.Message, seq_count: int) -> bytes:
        st = PUS_SERVICES.get(type(message))
        if st is None:
            raise ProtocolError(
                f"The pus codec carries {sorted(c.__name__ for c in PUS_SERVICES)}, got "
                f"{type(message).__name__}"
            )
        if not 0 <= seq_count < SEQ_COUNT_MODULO:
            raise ProtocolError(f"seq_count must be in [0, {SEQ_COUNT_MODULO}), got {seq_count}")
        data = _pack_data(message, self.apid)
        if message.IS_TELECOMMAND:
            packet = PusTc(service=st[0], message_subtype=st[1], apid=self.apid,
                           seq_count=seq_count, app_data=data, source_id=0, ack_flags=0)
        else:
            packet = PusTm(service=st[0], message_subtype=st[1],
                           timestamp=cds_short(self._clock_ns()), source_data=data,
                           apid=self.apid, seq_count=seq_count, message_counter=seq_count)
        return bytes(packet.pack())

    def decode(self, packet: bytes | bytearray) -> Received:
        packet = bytes(packet)
        header = check_space_packet(packet, MIN_PACKET_LEN, sec_header=True)
        version = packet[HEADER_LEN] >> 4
        if version != PUS_C_VERSION:
            raise ProtocolError(f"Expected PUS version 2 (PUS-C), got {version}", offset=HEADER_LEN)
        is_tc = header.packet_type == PacketType.TC
        service, subtype = packet[HEADER_LEN + 1], packet[HEADER_LEN + 2]
        cls = _BY_SERVICE.get((is_tc, service, subtype))
        if cls is None:
            raise ProtocolError(
                f"No DPU message is {'TC' if is_tc else 'TM'}[{service},{subtype}]",
                offset=HEADER_LEN + 1,
            )
        start = HEADER_LEN + _SEC_LEN[is_tc]
        try:
            message = _unpack_data(cls, packet[start:-_CRC_LEN])
        except ProtocolError as err:
            raise ProtocolError(f"{cls.__name__} data is invalid: {err}", offset=start) from err
        return Received(message, header.seq_count, header.apid, packet)

    def stream_decoder(
        self, inter_byte_timeout_s: float | None = None, byte_time_s: float = 0.0
    ) -> StreamDecoder:
        return StreamDecoder(inter_byte_timeout_s, byte_time_s, apid=self.apid,
                             expected_length=pus_expected_length, decode=self.decode)
