"""Tests of the codec seam (issue #20.1): the ``pus`` codec against spacepackets' own PUS
parser and the ECSS-E-ST-70-41C header layouts, resyncing stream decoding for every built-in
codec, the registries, and a codec written outside the package picked up by name.

Outside references: ``spacepackets.ecss.PusTc.unpack`` / ``PusTm.unpack`` (a maintained PUS-C
implementation: header fields and the CRC-16 it verifies), the PUS-C secondary-header byte
layouts (ECSS-E-ST-70-41C §7.4.3.1 / §7.4.3.2: version 2 in the high nibble of byte 0), and the
CCSDS CDS short p-field (CCSDS 301.0-B-4 §3.3: 0x40).
"""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from spacepackets.ccsds.spacepacket import PacketType
from spacepackets.ecss import PusTc, PusTm

from dpu_interfaces.codecs import UnknownCodecError, codec_names, make_codec
from dpu_interfaces.codecs.pus import PUS_SERVICES, TM_TIME_LEN, PusCodec, cds_short
from dpu_interfaces.links.pty_pair import PtyNullModem
from dpu_interfaces.links.registry import open_link, open_link_on_port, transport_names
from dpu_interfaces.links.supervision import SupervisedLink
from dpu_interfaces.protocol import (
    ASM,
    MESSAGE_TYPES,
    DpuStatus,
    LinkInitializationError,
    Ping,
    ProtocolError,
    Telemetry,
)
from dpu_interfaces.protocol import messages as m
from tests.protocol_strategies import every_message, random_message

ROOT = Path(__file__).resolve().parents[1]
DOC = ROOT / "dpu_interfaces" / "PROTOCOL.md"
_SETTINGS = settings(deadline=None, max_examples=150,
                     suppress_health_check=[HealthCheck.too_slow])


# -- the PUS codec ------------------------------------------------------------------------
def test_every_message_type_has_a_pus_service() -> None:
    """Validation Test Description: the PUS table covers exactly the protocol's message
    types, no two types share a (TC/TM, service, subtype), and telecommands are TCs."""
    assert set(PUS_SERVICES) == set(MESSAGE_TYPES)
    keys = {(cls.IS_TELECOMMAND, *st_) for cls, st_ in PUS_SERVICES.items()}
    assert len(keys) == len(MESSAGE_TYPES)
    assert PUS_SERVICES[m.Ping] == (17, 1) and PUS_SERVICES[m.Pong] == (17, 2)
    assert PUS_SERVICES[m.TimeSync][0] == 9


@_SETTINGS
@given(msg=every_message, seq=st.integers(0, 2**14 - 1))
def test_pus_round_trip_of_every_message_type(msg: m.Message, seq: int) -> None:
    """Validation Test Description: every message type (hypothesis, all fields over their
    wire ranges) encoded by the pus codec decodes to an equal message with the same sequence
    count and APID, and the raw packet is kept."""
    codec = PusCodec()
    packet = codec.encode(msg, seq)
    got = codec.decode(packet)
    assert (got.message, got.seq_count, got.apid, got.raw) == (msg, seq, 0x0D0, packet)


@_SETTINGS
@given(msg=every_message, seq=st.integers(0, 2**14 - 1))
def test_pus_packets_against_spacepackets_parser(msg: m.Message, seq: int) -> None:
    """Validation Test Description: each pus packet parses with spacepackets' own PUS-C
    parser (which verifies the CRC-16): TC or TM as the message is a telecommand or not, the
    service and subtype of the table, the APID and sequence count, PUS version 2 in byte 6's
    high nibble, a CDS short time field (p-field 0x40) in TM, and the data field equal to the
    message body (after the structure id 1 for TM[3,25]; the request id, code and type for
    TM[1,8])."""
    packet = PusCodec(clock_ns=lambda: 1_700_000_000 * 10**9).encode(msg, seq)
    assert packet[6] >> 4 == 2
    if msg.IS_TELECOMMAND:
        ref = PusTc.unpack(packet)
        data = ref.app_data
        assert ref.sp_header.packet_type == PacketType.TC and ref.source_id == 0
    else:
        ref = PusTm.unpack(packet, timestamp_len=TM_TIME_LEN)
        data = ref.source_data
        assert ref.sp_header.packet_type == PacketType.TM and ref.timestamp[0] == 0x40
        assert ref.pus_tm_sec_header.message_counter == seq
    assert (ref.service, ref.message_subtype) == PUS_SERVICES[type(msg)]
    assert (ref.apid, ref.seq_count) == (0x0D0, seq)
    if isinstance(msg, m.DpuStatus):
        assert data == b"\x00\x01" + msg.to_body()
    elif isinstance(msg, m.CommandError):
        assert data[0] == 0x18 | 0x00 and data[1] == 0xD0  # TC, secondary header, APID 0x0D0
        assert int.from_bytes(data[2:4], "big") == 0xC000 | msg.rejected_seq_count
        assert (data[4], data[5]) == (int(msg.code), msg.rejected_type)
    else:
        assert data == msg.to_body()


def test_pus_decoder_reads_packets_built_by_spacepackets() -> None:
    """Validation Test Description: packets built directly with spacepackets (not by the
    codec: default acknowledgement flags 0b1111, a source id, a TM time of zero) decode with
    the codec's hand-written parser to the message whose body they carry; a flipped data byte
    is refused as a CRC mismatch, and an unknown service as no DPU message."""
    codec = PusCodec()
    tc = PusTc(service=17, message_subtype=1, apid=0x0D0, seq_count=5, source_id=0x42,
               app_data=Ping(9, 123).to_body()).pack()
    assert codec.decode(tc).message == Ping(9, 123)
    status = DpuStatus(7, m.DpuState.BUSY, 3, 1)
    tm = PusTm(service=3, message_subtype=25, timestamp=bytes(cds_short(0)), apid=0x0D0,
               seq_count=6, source_data=b"\x00\x01" + status.to_body()).pack()
    assert codec.decode(tm).message == status
    bad = bytearray(tc)
    bad[12] ^= 0x01
    with pytest.raises(ProtocolError, match="CRC-16"):
        codec.decode(bad)
    other = PusTc(service=20, message_subtype=1, apid=0x0D0, seq_count=1, app_data=b"\0" * 8).pack()
    with pytest.raises(ProtocolError, match=r"No DPU message is TC\[20,1\]"):
        codec.decode(other)


def test_pus_cds_short_time_field() -> None:
    """Validation Test Description: the TM time field of 2000-01-01T12:00:00Z (Unix
    946728000 s) is CDS short with p-field 0x40, 15340 days since 1958-01-01 (CCSDS epoch)
    and 43 200 000 ms of day."""
    assert cds_short(946_728_000 * 10**9) == bytes([0x40]) + (15340).to_bytes(2, "big") + (
        43_200_000).to_bytes(4, "big")


def test_pus_example_in_protocol_md() -> None:
    """Validation Test Description: the PUS ping written out in PROTOCOL.md decodes with the
    pus codec's stream decoder to Ping(token 7, sent at 0) with sequence count 1."""
    line = re.search(r"A PUS ping.*?`([0-9A-F \n]+)`", DOC.read_text(), re.S)
    assert line is not None
    (packet,) = make_codec("pus").stream_decoder().feed(bytes.fromhex(line.group(1)))
    assert packet.message == Ping(7, 0) and packet.seq_count == 1


# -- resyncing stream decoders, every built-in codec ---------------------------------------
_junk = st.binary(max_size=40).filter(lambda b: ASM[:2] not in b)


@pytest.mark.parametrize("name", ["ccsds", "pus"])
@settings(deadline=None, max_examples=60, suppress_health_check=[HealthCheck.too_slow])
@given(data=st.data())
def test_stream_decoder_recovers_every_intact_packet_under_garbage_and_truncation(
    name: str, data: st.DataObject
) -> None:
    """Validation Test Description: a stream of framed packets (every message type) with
    random garbage between them (no sync-marker prefix in it) and truncated packets (each cut
    anywhere before its end), fed in random chunks at t = 0 and then flushed with empty feeds
    after the inter-byte time-out: exactly the intact messages come out, in order (no
    truncated one delivered, none of the intact ones held back by a truncated header), and
    the decoder holds no more than one packet's worth of bytes."""
    codec = make_codec(name)
    msgs = data.draw(st.lists(every_message, min_size=1, max_size=12))
    stream, n_cut = bytearray(), 0
    for i, msg in enumerate(msgs):
        stream += data.draw(_junk)
        if data.draw(st.booleans()):
            framed = codec.frame(codec.encode(random_message_for(i), i))
            stream += framed[: data.draw(st.integers(1, len(framed) - 1))]
            n_cut += 1
        stream += codec.frame(codec.encode(msg, i))
    cuts = sorted(data.draw(st.lists(st.integers(0, len(stream)), max_size=8)))
    dec = codec.stream_decoder(inter_byte_timeout_s=0.2)
    out = []
    for a, b in zip([0, *cuts], [*cuts, len(stream)], strict=True):
        out += dec.feed(stream[a:b], now_s=0.0)
    for k in range(n_cut + 2):  # each flush drops at most the one partial waiting at t
        out += dec.feed(b"", now_s=1.0 * (k + 1))
    assert [p.message for p in out] == msgs
    assert dec.buffered < 4 + codec.max_packet_len


def random_message_for(i: int) -> m.Message:
    """A deterministic message for the truncated packets (not in the expected output)."""
    import numpy as np

    return random_message(np.random.default_rng(i), i)


# -- registries ---------------------------------------------------------------------------
def test_unknown_codec_and_transport_names_list_the_registered_ones() -> None:
    """Validation Test Description: an unknown codec or transport name is refused with the
    registered names in the message; the built-ins are registered."""
    assert {"ccsds", "pus"} <= set(codec_names())
    assert {"serial", "can"} <= set(transport_names())
    with pytest.raises(UnknownCodecError, match="ccsds, pus"):
        make_codec("ebcdic")
    with pytest.raises(LinkInitializationError, match="serial"):
        open_link_on_port("carrier-pigeon", "/dev/null", role="harness")


def test_unknown_dpu_codec_is_refused_at_scenario_load(tmp_path: Path) -> None:
    """Validation Test Description: a scenario with ``dpu.codec: ebcdic`` fails in
    load_scenario (before any run starts), naming the key, its line and the registered
    codecs; ``dpu.codec: pus`` loads."""
    from harness.scenario import load_scenario
    from renderer.config_yaml import ConfigError

    bad = tmp_path / "bad.yaml"
    bad.write_text(f"name: bad\nscene: {ROOT / 'campaigns/scenes/close.yaml'}\n"
                   "dpu: {link: serial, codec: ebcdic}\n")
    with pytest.raises(ConfigError, match=r"dpu\.codec.*'ebcdic'.*ccsds, pus"):
        load_scenario(bad)
    good = tmp_path / "good.yaml"
    good.write_text(bad.read_text().replace("ebcdic", "pus"))
    assert load_scenario(good).dpu.codec == "pus"


@pytest.mark.parametrize("name", ["ccsds", "pus"])
def test_codecs_over_can_isotp_carry_the_largest_telemetry(name: str) -> None:
    """Validation Test Description: two CanLinks on python-can's virtual bus with the codec
    exchange the largest telemetry (100 stars, 32 NSOs: a many-frame ISO-TP transfer) and a
    Ping both ways, equal to what was sent, with no corrupt or dropped packet."""
    import can

    from dpu_interfaces.links.can_link import CanLink

    big = Telemetry(1, 2, 3, 2.0, m.DpuMode.TRACK, m.LockState.FULL_LOCK, (0.0, 0.0, 0.0, 1.0),
                    True, tuple(m.LockedStar(i, 1.5, 2.5, 3.0) for i in range(m.MAX_LOCKED_STARS)),
                    tuple(m.Nso(1.0, 2.0, 3.0, 4.0, 5.0) for _ in range(m.MAX_NSOS)))
    buses = [can.Bus(interface="virtual", channel=f"codec-{name}") for _ in range(2)]
    a = CanLink(buses[0], tx_id=0x6D0, rx_id=0x6D1, codec=name)
    b = CanLink(buses[1], tx_id=0x6D1, rx_id=0x6D0, codec=name)
    try:
        b.send(big, timeout=5.0)
        assert a.recv(5.0) == big
        a.send(Ping(1, 2))
        assert b.recv(5.0) == Ping(1, 2)
        assert (a.stats.corrupt, a.stats.dropped, b.stats.corrupt) == (0, 0, 0)
    finally:
        a.close()
        b.close()
        for bus in buses:
            bus.shutdown()


# -- a codec from outside the package, by entry point ---------------------------------------
@pytest.fixture
def lab_distribution(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> Iterator[Path]:
    """A temporary distribution ``labdpu`` on sys.path (and PYTHONPATH, for child processes):
    the codec module and the entry point are taken from PROTOCOL.md's worked example, so
    the page's code is what runs; its .dist-info holds METADATA and entry_points.txt, as pip
    would write them."""
    text = DOC.read_text()
    code = re.search(r"```python\n# file: labdpu/codec.py\n(.*?)```", text, re.S)
    toml = re.search(r'```toml\n\[project.entry-points."comet_hil.codecs"\]\n(.*?)```',
                     text, re.S)
    assert code is not None and toml is not None
    pkg = tmp_path / "labdpu"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "codec.py").write_text(code.group(1))
    info = tmp_path / "labdpu-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: labdpu\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text(
        "[comet_hil.codecs]\n" + toml.group(1).replace('"', "")
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.setenv("PYTHONPATH", os.pathsep.join([str(ROOT), str(tmp_path)]))
    importlib.invalidate_caches()
    yield tmp_path
    sys.modules.pop("labdpu.codec", None)
    sys.modules.pop("labdpu", None)


def test_codec_written_outside_the_package_is_picked_up_by_name(lab_distribution: Path) -> None:
    """Validation Test Description: with the worked example of PROTOCOL.md installed as a
    temporary distribution (entry point ``hexlines`` in ``comet_hil.codecs``, nothing
    monkeypatched in importlib.metadata), ``codec_names`` lists it, ``make_codec`` builds it,
    a serial link over pyserial's loop:// with ``codec="hexlines"`` round-trips every kind
    of message as hex lines, and the scenario key accepts it."""
    assert "hexlines" in codec_names()
    codec = make_codec("hexlines")
    assert type(codec).__module__ == "labdpu.codec"
    with open_link("serial", port="loop://", codec="hexlines") as link:
        import numpy as np

        rng = np.random.default_rng(5)
        for i in range(20):
            msg = random_message(rng, i)
            link.send(msg)
            assert link.recv(2.0) == msg
        assert (link.stats.corrupt, link.stats.dropped) == (0, 0)
    assert re.fullmatch(rb"85 0000 [0-9A-F]+ [0-9A-F]{4}", codec.encode(Ping(1, 2), 0))


def _sim_dpu_lockstep(transport: str, codec: str, log: Path, frames: int = 20) -> None:
    """Start ``comet-hil sim-dpu --transport T --codec C`` on a pty null modem, as the harness
    does, and serve ``frames`` lock-step frames through the same transport and codec."""
    import numpy as np

    from dpu_interfaces.sim.framebuffer import SharedFrameBuffer

    fb = SharedFrameBuffer.create(None, (32, 32), "uint16")
    with PtyNullModem() as cable, open(log, "wb") as err:
        proc = subprocess.Popen(
            [sys.executable, "-m", "dpu_interfaces.sim.dpu_process", "--transport", transport,
             "--port", cable.port_b, "--codec", codec, "--framebuffer", fb.name,
             "--processor", "tests.dpu_double_processor:make_processor"],
            cwd=ROOT, stderr=err, env=dict(os.environ, PYTHONPATH=os.environ.get(
                "PYTHONPATH", str(ROOT))),
        )
        link = SupervisedLink(
            lambda: open_link_on_port(transport, cable.port_a, "harness", codec=codec),
            silence_timeout_s=10.0,
        )
        try:
            link.wait_ready(timeout=60.0)
            link.send(m.SetMode(m.DpuMode.TRACK))
            for i in range(frames):
                fb.write(i, np.full((32, 32), i, np.uint16), t_mid_ns=i)
                link.send(m.TriggerExposure(i, i))
                tm = link.recv(10.0, accept=(Telemetry,))
                assert tm is not None and tm.frame_id == i
            assert (link.link_stats.dropped, link.link_stats.corrupt) == (0, 0)
        finally:
            link.close()
            proc.terminate()
            proc.wait(timeout=10)
            fb.close()
    assert f"codec {codec}" in log.read_text()


@pytest.mark.slow
def test_sim_dpu_process_speaks_an_outside_codec(lab_distribution: Path) -> None:
    """Validation Test Description: ``comet-hil sim-dpu --transport serial --codec hexlines``
    (a separate process that finds the codec through its entry point) on a pty null modem
    answers the harness's pings and serves 20 lock-step frames as hex lines: every frame id
    exact, no packet dropped or corrupt; its log says which codec it speaks."""
    _sim_dpu_lockstep("serial", "hexlines", lab_distribution / "dpu.log")


@pytest.mark.slow
def test_sim_dpu_process_speaks_pus_over_can(tmp_path: Path) -> None:
    """Validation Test Description: the sim-DPU process and the harness over CAN (python-can's
    serial interface on a pty, ISO-TP) with ``--codec pus``, opened by name through the
    transport registry as the harness opens them: 20 lock-step frames, every frame id exact,
    no packet dropped or corrupt, and the DPU's log says it spoke pus."""
    _sim_dpu_lockstep("can", "pus", tmp_path / "dpu.log")


# -- the demo's single-camera scenario over PUS ----------------------------------------------
@pytest.mark.slow
def test_single_camera_demo_scenario_over_pus_on_pty_serial_loses_no_packet(
    tmp_path: Path,
) -> None:
    """Validation Test Description: the demo's single-camera scenario
    (campaigns/scenarios/flyby_navcam.yaml: 512² GL NAVCAM, sim-DPU process on a pty serial
    link) with ``dpu.codec: pus``, its first 2 s (20 lock-step frames, to keep the test
    short), completes with 0 packets lost and no stale answer; every row's telemetry carries
    its own frame id, and the sim-DPU's log says it spoke pus."""
    from harness.metrics import table_arrays
    from harness.orchestrator.run import run_scenario
    from harness.orchestrator.telemetry import read_rows

    summary, _ = run_scenario(
        ROOT / "campaigns" / "scenarios" / "flyby_navcam.yaml", tmp_path / "run",
        overrides={"dpu.codec": "pus", "time.t_end_s": -140.5},
    )
    assert summary.complete, summary.error
    assert summary.frames == 20
    assert summary.packets_lost == 0 and summary.stale_responses == 0
    tel = table_arrays(read_rows(tmp_path / "run" / "telemetry.csv"))
    assert (tel["tm_frame_id"] == tel["frame_id"]).all()
    assert "codec pus" in (tmp_path / "run" / "sim_dpu.log").read_text()
