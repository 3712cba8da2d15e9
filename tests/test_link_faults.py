"""Links under faults (issue #16): byte streams written from dpu_interfaces/PROTOCOL.md.

Each test fails on the code before #16: a truncated packet stalled the stream decoder, a
restart of the DPU read as thousands of lost or reordered packets, a swap counted as a drop
and an out-of-order, a duplicate was delivered, foreign and idle APIDs were decoded as DPU
packets, a CAN FD frame was accepted on classic CAN, and after bus-off every call raised.
"""

from __future__ import annotations

import collections
import itertools
import time

import can
import pytest

from dpu_interfaces.links.base import DpuLink
from dpu_interfaces.links.can_link import CAN_ERR_BUSOFF, CanLink
from dpu_interfaces.links.pty_pair import PtyNullModem
from dpu_interfaces.links.serial_link import SerialLink
from dpu_interfaces.protocol import (
    APID_DPU,
    APID_IDLE,
    MAX_PACKET_LEN,
    DecodedPacket,
    DpuMode,
    DpuState,
    DpuStatus,
    LinkOperationError,
    LockedStar,
    LockState,
    Ping,
    Pong,
    StreamDecoder,
    Telemetry,
    decode_packet,
    encode_packet,
    expected_packet_length,
    frame,
)

_channels = itertools.count()
TIMEOUT_S = 0.2  # inter-byte time-out used below


def _tm(frame_id: int, n_stars: int = 0) -> Telemetry:
    return Telemetry(frame_id=frame_id, t_mid_ns=frame_id * 10**8, exposure_time_us=100,
                     gain_e_per_dn=2.0, mode=DpuMode.TRACK, lock_state=LockState.NO_LOCK,
                     q_CN=(0.0, 0.0, 0.0, 1.0), q_valid=False,
                     stars=tuple(LockedStar(i, 1.0, 1.0, 1.0) for i in range(n_stars)))


def _pong(i: int) -> Pong:
    return Pong(token=i, t_ping_ns=i, t_dpu_ns=i)


# -- stall-free decoding --------------------------------------------------------------------
def test_truncated_packet_then_good_packet_is_delivered_within_the_inter_byte_timeout() -> None:
    """Validation Test Description: a framed telemetry packet cut after 20 of its 71 bytes,
    then one good Pong (34 bytes framed, fewer than the 51 the cut header still claims). The
    decoder is driven with explicit times: nothing may come out before the inter-byte
    time-out (0.2 s),
    and the Pong must come out on the first poll after it, with the stale candidate counted.
    Before #16 the Pong stayed buffered until ~17 more bytes arrived."""
    dec = StreamDecoder(inter_byte_timeout_s=TIMEOUT_S)
    cut = frame(encode_packet(_tm(1), seq_count=0))[:20]
    good = frame(encode_packet(_pong(7), seq_count=1))
    assert dec.feed(cut, now_s=0.0) == []
    assert dec.feed(good, now_s=0.001) == []
    assert dec.feed(b"", now_s=0.1) == []
    out = dec.feed(b"", now_s=TIMEOUT_S + 0.001)
    assert [p.message for p in out] == [_pong(7)]
    assert dec.stats.stale_partials == 1 and dec.buffered < 4


def test_truncated_packet_over_a_pty_serial_link_does_not_stall_the_next() -> None:
    """Validation Test Description: the same cut packet and good Pong written as raw bytes
    into one end of a pty null modem; the SerialLink at the other end (inter-byte time-out
    0.2 s) must deliver the Pong within a 2 s receive (before #16: None, the decoder waiting
    for bytes the cut header claimed)."""
    import serial

    with PtyNullModem() as cable:
        raw = serial.Serial(cable.port_b, timeout=0.1)
        link = SerialLink(cable.port_a, inter_byte_timeout_s=TIMEOUT_S)
        try:
            raw.write(frame(encode_packet(_tm(1), seq_count=0))[:20])
            raw.write(frame(encode_packet(_pong(7), seq_count=1)))
            assert link.recv(2.0) == _pong(7)
            assert link.stats.corrupt == 1
        finally:
            link.close()
            raw.close()


def test_stale_partial_is_dropped_at_its_deadline_not_at_the_next_read_poll() -> None:
    """Validation Test Description: a SerialLink whose read poll period (5 s) is 25 times
    its inter-byte time-out (0.2 s) gets a cut packet and a good Pong at once. The decoder
    says when the cut one goes stale (``expires_at_s``: its marker's arrival + the time-out
    + the claimed length at the baud rate) and the link wakes for it, so the Pong must come
    within half a poll period (2.5 s: room for a loaded machine). Before the fix the link
    slept a whole poll period (5 s) before noticing."""
    import serial

    with PtyNullModem() as cable:
        raw = serial.Serial(cable.port_b, timeout=0.1)
        link = SerialLink(cable.port_a, poll_s=5.0, inter_byte_timeout_s=TIMEOUT_S)
        try:
            t0 = time.monotonic()
            raw.write(frame(encode_packet(_tm(1), seq_count=0))[:20]
                      + frame(encode_packet(_pong(7), seq_count=1)))
            assert link.recv(10.0) == _pong(7)
            assert time.monotonic() - t0 < 2.5
            assert link.decoder.expires_at_s is None  # nothing waits any more
        finally:
            link.close()
            raw.close()


def test_decoder_reports_when_the_waiting_partial_goes_stale() -> None:
    """Validation Test Description: the deadline a reader sizes its read time-out by is the
    arrival of the candidate's last byte + the inter-byte time-out + the time of the bytes
    still missing (PROTOCOL.md "Inter-byte time-out"; a telemetry packet of 67 bytes after
    its marker, cut one byte short so its star/NSO counts are in, at 1e-4 s per byte: one
    byte missing); it is None before any partial waits and after the partial is dropped."""
    dec = StreamDecoder(inter_byte_timeout_s=TIMEOUT_S, byte_time_s=1e-4)
    assert dec.expires_at_s is None
    pkt = encode_packet(_tm(1), seq_count=0)
    dec.feed(frame(pkt)[:-1], now_s=10.0)
    assert dec.expires_at_s == pytest.approx(10.0 + TIMEOUT_S + 1 * 1e-4, abs=1e-12)
    dec.feed(b"", now_s=11.0)
    assert dec.expires_at_s is None and dec.stats.stale_partials == 1


def test_buffered_good_packet_behind_a_stale_partial_comes_out_at_the_deadline() -> None:
    """Validation Test Description: the benchmark's case with an injected clock: a telemetry
    packet of 50 stars (867 bytes after its marker) cut after 80, and a good Pong, arrive in
    one read at t = 5 s (1e-4 s per byte). The deadline is the last byte's arrival + the
    time-out + the bytes still missing × the byte time (PROTOCOL.md; nothing comes out a
    nanosecond before it); a feed of no bytes *at* the deadline drops the partial and
    delivers the buffered Pong in that same call: no extra poll, no later read needed to
    re-scan the buffer. Before this fix the deadline counted the claimed length from the
    read (0.011 s later here) and the drop needed a feed strictly after it."""
    bt = 1e-4
    dec = StreamDecoder(inter_byte_timeout_s=TIMEOUT_S, byte_time_s=bt)
    cut = frame(encode_packet(_tm(1, n_stars=50), seq_count=0))
    data = cut[:80] + frame(encode_packet(_pong(9), seq_count=1))
    assert dec.feed(data, now_s=5.0) == []
    deadline = 5.0 + TIMEOUT_S + (len(cut) - len(data)) * bt  # bytes still missing
    assert dec.expires_at_s == pytest.approx(deadline, abs=1e-12)
    assert dec.feed(b"", now_s=deadline - 1e-9) == []
    assert [p.message for p in dec.feed(b"", now_s=dec.expires_at_s)] == [_pong(9)]
    assert dec.stats.stale_partials == 1 and dec.expires_at_s is None


def test_later_bytes_do_not_push_a_stale_partials_deadline_back() -> None:
    """Validation Test Description: a cut header claiming 867 bytes, then one Pong fragment
    every 0.1 s (half the time-out; each completes nothing): the deadline set at the first
    read must not move, else slow traffic behind a stale header would wait for all 868 bytes
    (~4 s here: the stall of #16). The Pongs complete at their deadline-time feed."""
    dec = StreamDecoder(inter_byte_timeout_s=TIMEOUT_S, byte_time_s=1e-4)
    assert dec.feed(frame(encode_packet(_tm(1, n_stars=50), seq_count=0))[:80], now_s=0.0) == []
    deadline = dec.expires_at_s
    pong = frame(encode_packet(_pong(3), seq_count=1))
    assert dec.feed(pong[:20], now_s=0.1) == []
    assert dec.expires_at_s == deadline
    out = dec.feed(pong[20:], now_s=deadline)
    assert [p.message for p in out] == [_pong(3)] and dec.stats.stale_partials == 1


def test_header_claiming_more_than_the_largest_packet_is_refused_from_six_bytes() -> None:
    """Validation Test Description: a TM header (APID 0x0D0, unsegmented) whose data length
    claims MAX_PACKET_LEN + 1 bytes is refused (-1) from its six header bytes alone, and one
    claiming exactly the largest telemetry packet still asks for more bytes (0)."""
    def header(total: int) -> bytes:
        return bytes((0x00, APID_DPU, 0xC0, 0x00)) + (total - 7).to_bytes(2, "big")

    assert expected_packet_length(header(MAX_PACKET_LEN + 1)) == -1
    assert expected_packet_length(header(MAX_PACKET_LEN)) == 0


# -- APIDs ------------------------------------------------------------------------------------
def test_foreign_and_idle_apids_are_counted_and_ignored() -> None:
    """Validation Test Description: a Ping of APID 0x123 and an idle packet (APID 0x7FF), each
    CRC-valid, between two DPU pings: only the two DPU pings come out of the decoder, and the
    two others are counted as foreign and idle (not as corrupt)."""
    dec = StreamDecoder()
    stream = b"".join(frame(encode_packet(Ping(token=i, t_sent_ns=0), seq_count=i, apid=a))
                      for i, a in enumerate((APID_DPU, 0x123, APID_IDLE, APID_DPU)))
    out = dec.feed(stream)
    assert [p.message.token for p in out] == [0, 3]
    assert (dec.stats.foreign_apid, dec.stats.idle_packets, dec.stats.corrupt) == (1, 1, 0)


# -- sequence accounting ------------------------------------------------------------------------
class _ScriptedLink(DpuLink):
    """A link whose incoming packets are given as (message, sequence count, APID)."""

    def __init__(self, script: list[tuple[object, int, int]]) -> None:
        super().__init__()
        self._rx = collections.deque(
            decode_packet(encode_packet(m, seq_count=s, apid=a)) for m, s, a in script
        )

    def _send_packet(self, packet: bytes, timeout: float) -> None:
        return None

    def _recv_internal(self, timeout: float) -> DecodedPacket | None:
        return self._rx.popleft() if self._rx else None

    def _close_internal(self) -> None:
        return None

    def drain(self) -> list[object]:
        out = []
        while self._rx:
            if (m := self.recv(0.0)) is not None:
                out.append(m)
        return out


@pytest.mark.parametrize("before", [1000, 10000])
def test_dpu_restart_is_not_counted_as_lost_or_reordered_packets(before: int) -> None:
    """Validation Test Description: a DPU sends `before` pongs, restarts (sequence count back
    to 0) and sends 200 more. No packet may be counted dropped or out of order (before #16:
    every later packet out of order after 1000, 6384 phantom drops after 10000); one sequence
    reset is counted and all 1200/10200 packets are delivered."""
    seqs = list(range(before)) + list(range(200))
    link = _ScriptedLink([(_pong(i), s % 16384, APID_DPU) for i, s in enumerate(seqs)])
    assert len(link.drain()) == len(seqs)
    st = link.stats
    assert (st.dropped, st.out_of_order, st.duplicates, st.seq_resets) == (0, 0, 0, 1)


def test_dpu_restart_announced_by_a_new_boot_id_rebases_the_count() -> None:
    """Validation Test Description: a DPU's DpuStatus (boot id 1), 30 pongs, then after a
    restart a DpuStatus with boot id 2 at sequence count 0 and 5 pongs: 0 dropped, 0 out of
    order, one peer restart counted."""
    script = [(DpuStatus(1, DpuState.READY, 0, 0), 0, APID_DPU)]
    script += [(_pong(i), i + 1, APID_DPU) for i in range(30)]
    script += [(DpuStatus(2, DpuState.STARTING, 0, 0), 0, APID_DPU)]
    script += [(_pong(i), i + 1, APID_DPU) for i in range(5)]
    link = _ScriptedLink(script)
    assert len(link.drain()) == len(script)
    st = link.stats
    assert (st.dropped, st.out_of_order, st.peer_restarts) == (0, 0, 1)


def test_swap_counts_one_out_of_order_and_no_drop() -> None:
    """Validation Test Description: sequence counts 0, 1, 3, 2, 4: all five delivered, one
    out-of-order packet, no drop (before #16: one drop and one out-of-order)."""
    link = _ScriptedLink([(_pong(s), s, APID_DPU) for s in (0, 1, 3, 2, 4)])
    assert [m.token for m in link.drain()] == [0, 1, 3, 2, 4]
    assert (link.stats.dropped, link.stats.out_of_order) == (0, 1)


def test_duplicate_is_dropped_and_counted() -> None:
    """Validation Test Description: sequence counts 0, 1, 1, 2 (the second 1 a copy): three
    packets delivered, one duplicate counted, none dropped or out of order (before #16 the
    copy was delivered)."""
    link = _ScriptedLink([(_pong(s), s, APID_DPU) for s in (0, 1, 1, 2)])
    assert [m.token for m in link.drain()] == [0, 1, 2]
    st = link.stats
    assert (st.duplicates, st.dropped, st.out_of_order) == (1, 0, 0)


def test_foreign_apid_packets_are_not_delivered_by_a_link() -> None:
    """Validation Test Description: on a link (the CAN path hands whole packets to the base),
    a pong of APID 0x123 and an idle packet between DPU pongs are counted and not delivered,
    and do not disturb the sequence count."""
    link = _ScriptedLink([(_pong(0), 0, APID_DPU), (_pong(9), 5, 0x123),
                          (_pong(8), 9, APID_IDLE), (_pong(1), 1, APID_DPU)])
    assert [m.token for m in link.drain()] == [0, 1]
    st = link.stats
    assert (st.foreign_apid, st.idle_packets, st.dropped) == (1, 1, 0)


# -- CAN --------------------------------------------------------------------------------------
def _isotp_single_frame_fd(payload: bytes) -> bytes:
    """An ISO 15765-2 CAN FD single frame (escape: PCI 0x00, then the length)."""
    return bytes((0x00, len(payload))) + payload + bytes(64 - 2 - len(payload))


def test_fd_frame_is_refused_on_a_classic_can_link() -> None:
    """Validation Test Description: a 64-byte CAN FD frame carrying a valid Pong as an ISO-TP
    FD single frame arrives at a classic-CAN link: not delivered, counted as an FD frame
    refused and a transport error (not a lost packet); a classic multi-frame Pong after it
    still arrives."""
    ch = f"fd{next(_channels)}"
    bus, peer_bus = (can.Bus(interface="virtual", channel=ch) for _ in range(2))
    link = CanLink(bus, tx_id=0x6D0, rx_id=0x6D1, fd=False)
    peer = CanLink(peer_bus, tx_id=0x6D1, rx_id=0x6D0, fd=False)
    try:
        packet = encode_packet(_pong(5), seq_count=0)
        peer_bus.send(can.Message(arbitration_id=0x6D1, is_extended_id=False, is_fd=True,
                                  data=_isotp_single_frame_fd(packet)))
        assert link.recv(0.5) is None
        assert link.fd_frames_refused == 1 and link.stats.transport_errors == 1
        assert link.stats.corrupt == 0
        peer.send(_pong(6))
        assert link.recv(2.0) == _pong(6)
    finally:
        link.close()
        peer.close()
        bus.shutdown()
        peer_bus.shutdown()


def test_can_link_recovers_from_bus_off_with_back_off_and_a_link_event() -> None:
    """Validation Test Description: a bus-off error frame arrives; the next recv raises
    LinkOperationError naming bus-off (reported, not swallowed), and within 2 s of retries
    the link (which opened its own virtual bus) recovers by itself: a Pong sent by the peer
    afterwards arrives, and LinkStats.link_events holds the fault and the recovery. Before
    #16 every later call raised until a new link was opened."""
    ch = f"busoff{next(_channels)}"
    link = CanLink(interface="virtual", channel=ch, tx_id=0x6D0, rx_id=0x6D1)
    peer_bus = can.Bus(interface="virtual", channel=ch)
    peer = CanLink(peer_bus, tx_id=0x6D1, rx_id=0x6D0)
    try:
        peer_bus.send(can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True, dlc=8,
                                  data=bytes(8)))
        with pytest.raises(LinkOperationError, match="bus-off"):
            link.recv(1.0)
        deadline = time.monotonic() + 2.0
        recovered = False
        while time.monotonic() < deadline and not recovered:
            try:
                link.recv(0.05)
                recovered = True
            except LinkOperationError:
                time.sleep(0.05)
        assert recovered
        peer.send(_pong(3))
        assert link.recv(2.0) == _pong(3)
        assert [e.split(":")[0] for e in link.stats.link_events] == ["fault", "recovered"]
    finally:
        link.close()
        peer.close()
        peer_bus.shutdown()


def test_watchdog_counts_silence_only_while_listening_and_adds_it_up() -> None:
    """Validation Test Description: a supervised link to a peer that never answers (a scripted
    link with nothing to receive), watchdog 0.4 s, ping period 0.05 s. (1) After 0.6 s away
    (not listening), a 0.1 s receive must return None, not raise: the time away is not the
    peer's silence (before #16 it raised DpuLostError at once). (2) Receives of 0.15 s with
    0.3 s away between them must still add up to a loss within five of them (0.75 s of
    listening), so a dead DPU behind short per-frame waits is still declared lost."""
    from dpu_interfaces.links.supervision import DpuLostError, SupervisedLink

    link = SupervisedLink(lambda: _ScriptedLink([]), silence_timeout_s=0.4, ping_period_s=0.05)
    time.sleep(0.6)
    assert link.recv(0.1) is None
    with pytest.raises(DpuLostError):
        for _ in range(5):
            time.sleep(0.3)
            link.recv(0.15)
    assert link.stats.losses == 1


def test_a_packet_completed_late_by_a_reader_that_was_away_is_not_dropped() -> None:
    """Validation Test Description: a Pong whose first 10 bytes are fed at t = 0 and the rest
    at t = 1 s (five inter-byte time-outs later: the bytes were there, the reader was not)
    must be delivered, with no stale candidate counted: the time-out drops only a candidate
    that the bytes fed since still leave incomplete."""
    dec = StreamDecoder(inter_byte_timeout_s=TIMEOUT_S)
    pkt = frame(encode_packet(_pong(4), seq_count=0))
    assert dec.feed(pkt[:10], now_s=0.0) == []
    assert [p.message for p in dec.feed(pkt[10:], now_s=1.0)] == [_pong(4)]
    assert dec.stats.stale_partials == 0


def test_can_send_to_a_peer_that_does_not_listen_is_a_timeout_not_a_link_failure() -> None:
    """Validation Test Description: a multi-frame ISO-TP send (a 71-byte telemetry packet)
    on a virtual bus where nobody answers with flow control, given 3 s, fails after the
    1 s flow-control time-out as ``LinkTimeoutError`` — what the sim-DPU drops and carries
    on after (the harness closed its end) — not as a link failure that ends the DPU
    process (seen as exit status 1 at shutdown of a loaded run before this)."""
    from dpu_interfaces.protocol import LinkTimeoutError

    bus = can.Bus(interface="virtual", channel=f"nobody{next(_channels)}")
    link = CanLink(bus, tx_id=0x6D1, rx_id=0x6D0)
    try:
        with pytest.raises(LinkTimeoutError, match="no flow control"):
            link.send(_tm(1), timeout=3.0)
    finally:
        link.close()
        bus.shutdown()
