"""Tests of dpu_interfaces/PROTOCOL.md against the code, and of the CRC against references."""

from __future__ import annotations

import re
from pathlib import Path

import crc
from hypothesis import given, settings
from hypothesis import strategies as st

from dpu_interfaces.protocol import (
    CRC16_CHECK_VALUE,
    DpuMode,
    LockedStar,
    LockState,
    Nso,
    StreamDecoder,
    Telemetry,
    TriggerExposure,
    crc16_ccitt,
)

DOC = Path(__file__).resolve().parents[1] / "dpu_interfaces" / "PROTOCOL.md"


def test_worked_hex_example_decodes_to_the_documented_values() -> None:
    """Validation Test Description: the hex block of PROTOCOL.md's worked example, fed to the
    stream decoder, yields exactly one packet, sequence count 42, whose Telemetry equals the
    values stated in the prose (all exactly representable, so exact equality)."""
    block = re.search(r"```hex\n(.*?)```", DOC.read_text(), re.S)
    assert block is not None
    packets = StreamDecoder().feed(bytes.fromhex(block.group(1)))
    assert len(packets) == 1 and packets[0].seq_count == 42
    assert packets[0].message == Telemetry(
        frame_id=1000, t_mid_ns=1_500_000_000, exposure_time_us=20000, gain_e_per_dn=2.0,
        mode=DpuMode.TRACK, lock_state=LockState.FULL_LOCK, q_CN=(0.0, 0.0, 0.0, 1.0),
        q_valid=True, stars=(LockedStar(32349, 512.25, 300.5, 15000.0),),
        nsos=(Nso(520.0, 511.5, 250000.0, 12.0, 85.0),),
    )


def test_trigger_example_decodes() -> None:
    """Validation Test Description: the trigger example in PROTOCOL.md decodes to
    TriggerExposure(frame 1000, 1.5 s) with sequence count 7."""
    line = re.search(r"A trigger for that frame.*?`([0-9A-F \n]+)`", DOC.read_text(), re.S)
    assert line is not None
    (packet,) = StreamDecoder().feed(bytes.fromhex(line.group(1)))
    assert packet.message == TriggerExposure(1000, 1_500_000_000) and packet.seq_count == 7


def test_crc_check_value_against_the_catalogue() -> None:
    """Validation Test Description: CRC-16-CCITT (init 0xFFFF) of ASCII "123456789" equals the
    standard check value 0x29B1 (CRC-16/IBM-3740 in Greg Cook's catalogue), exactly."""
    assert CRC16_CHECK_VALUE == 0x29B1
    assert crc16_ccitt(b"123456789") == 0x29B1


@settings(deadline=None, max_examples=300)
@given(data=st.binary(max_size=600))
def test_crc_against_the_crc_package(data: bytes) -> None:
    """Validation Test Description: for random byte strings the CRC equals the independent
    pure-Python `crc` package's Crc16.IBM_3740 (poly 0x1021, init 0xFFFF), exactly."""
    reference = crc.Calculator(crc.Crc16.IBM_3740)
    assert crc16_ccitt(data) == reference.checksum(data)


def test_command_error_example_decodes() -> None:
    """Validation Test Description: the CommandError example of PROTOCOL.md's error-status
    section decodes to CommandError(rejected count 11, type 0x86 TimeSync, INVALID_VALUE),
    DPU sequence count 5, CRC included."""
    from dpu_interfaces.protocol import CommandError, ErrorCode

    line = re.search(r"Example: the answer to a `TimeSync`.*?`([0-9A-F \n]+)`", DOC.read_text(),
                     re.S)
    assert line is not None
    (packet,) = StreamDecoder().feed(bytes.fromhex(line.group(1)))
    assert packet.message == CommandError(11, 0x86, ErrorCode.INVALID_VALUE)
    assert packet.seq_count == 5
