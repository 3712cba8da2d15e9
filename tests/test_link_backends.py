"""Tests of dpu_interfaces.links: one back-to-back test class over every backend, plus
CAN logging/bus-off, the registry, fault injection and the watchdog."""

from __future__ import annotations

import itertools
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import can
import numpy as np
import pytest

from dpu_interfaces.links import (
    FaultInjectingLink,
    FaultSchedule,
    SupervisedLink,
    Watchdog,
    open_link,
    parse_can_spec,
)
from dpu_interfaces.links.base import DpuLink
from dpu_interfaces.links.can_link import CAN_ERR_BUSOFF, CanLink
from dpu_interfaces.links.pty_pair import PtyNullModem
from dpu_interfaces.links.serial_link import SerialLink
from dpu_interfaces.links.supervision import DpuLostError
from dpu_interfaces.protocol import (
    LinkInitializationError,
    LinkOperationError,
    Ping,
    Pong,
    Telemetry,
)
from tests.protocol_strategies import random_message

_channels = itertools.count()


@pytest.fixture(params=["pty-serial", "can-virtual", "can-fd-virtual"])
def pair(request: pytest.FixtureRequest) -> Iterator[tuple[DpuLink, DpuLink]]:
    if request.param == "pty-serial":
        cable = PtyNullModem()
        a, b = SerialLink(cable.port_a), SerialLink(cable.port_b)
        yield a, b
        a.close()
        b.close()
        cable.close()
        return
    fd = request.param == "can-fd-virtual"
    ch = f"b2b{next(_channels)}"
    buses = [can.Bus(interface="virtual", channel=ch) for _ in range(2)]
    a = CanLink(buses[0], tx_id=0x6D0, rx_id=0x6D1, fd=fd)
    b = CanLink(buses[1], tx_id=0x6D1, rx_id=0x6D0, fd=fd)
    yield a, b
    a.close()
    b.close()
    for bus in buses:
        bus.shutdown()


class TestBackToBack:
    def test_messages_arrive_intact_and_in_order(self, pair: tuple[DpuLink, DpuLink]) -> None:
        """Validation Test Description: 100 messages of every kind (telemetry up to 12 stars,
        i.e. multi-frame ISO-TP) each way arrive equal to what was sent, in order, with no
        dropped, corrupt or out-of-order packet counted, on each backend."""
        a, b = pair
        rng = np.random.default_rng(3)
        for i in range(100):
            m = random_message(rng, i)
            a.send(m)
            assert b.recv(2.0) == m
            b.send(m)
            assert a.recv(2.0) == m
        for link in pair:
            assert (link.stats.dropped, link.stats.corrupt, link.stats.out_of_order) == (0, 0, 0)
            assert link.stats.received == 100

    def test_recv_times_out_and_filters(self, pair: tuple[DpuLink, DpuLink]) -> None:
        """Validation Test Description: recv on a silent link returns None after its timeout
        (0.2 s, within 0.2 s of slack), and a type filter skips a Ping to return the
        Telemetry behind it, counting the skipped one."""
        a, b = pair
        t0 = time.monotonic()
        assert b.recv(0.2) is None
        assert 0.2 <= time.monotonic() - t0 < 0.4
        rng = np.random.default_rng(0)
        tm = random_message(rng, 5)
        while not isinstance(tm, Telemetry):
            tm = random_message(rng, 5)
        a.send(Ping(token=1, t_sent_ns=0))
        a.send(tm)
        assert b.recv(2.0, accept=(Telemetry,)) == tm
        assert b.stats.filtered == 1

    def test_dropped_packets_are_counted_from_sequence_gaps(
        self, pair: tuple[DpuLink, DpuLink]
    ) -> None:
        """Validation Test Description: the sender's fault wrapper drops packets 3 and 4 of 10
        (a silence window); the receiver gets the other 8 and counts exactly 2 dropped from
        the CCSDS sequence counts."""
        a, b = pair
        faulty = FaultInjectingLink(a, FaultSchedule(seed=1, silent_windows=((3, 5),),
                                                     directions=("tx",)))
        for i in range(10):
            faulty.send(Ping(token=i, t_sent_ns=0))
        got = [b.recv(1.0) for _ in range(8)]
        assert [m.token for m in got] == [0, 1, 2, 5, 6, 7, 8, 9]
        assert b.stats.dropped == 2


def test_can_log_replays_with_can_logreader(tmp_path: Path) -> None:
    """Validation Test Description: with an .asc and a .blf log on each end, one 100+-byte
    telemetry packet each way is logged; can.LogReader reads back the same number of frames
    on both ends (every frame seen is sent by one end and received by the other), with the
    two arbitration ids."""
    ch = f"log{next(_channels)}"
    buses = [can.Bus(interface="virtual", channel=ch) for _ in range(2)]
    a = CanLink(buses[0], tx_id=0x6D0, rx_id=0x6D1, log_path=str(tmp_path / "a.asc"))
    b = CanLink(buses[1], tx_id=0x6D1, rx_id=0x6D0, log_path=str(tmp_path / "b.blf"))
    rng = np.random.default_rng(11)
    tm = random_message(rng, 1)
    while not isinstance(tm, Telemetry) or len(tm.stars) < 5:
        tm = random_message(rng, 1)
    a.send(tm)
    assert b.recv(2.0) == tm
    b.send(tm)
    assert a.recv(2.0) == tm
    for link in (a, b):
        link.close()
    for bus in buses:
        bus.shutdown()
    frames_a = list(can.LogReader(str(tmp_path / "a.asc")))
    frames_b = list(can.LogReader(str(tmp_path / "b.blf")))
    assert len(frames_a) == len(frames_b) > 2 * (len(tm.to_body()) // 7)
    assert {f.arbitration_id for f in frames_a} == {0x6D0, 0x6D1}


def test_can_bus_off_is_reported() -> None:
    """Validation Test Description: a bus-off error frame (SocketCAN CAN_ERR_BUSOFF class)
    arriving on the bus makes the next recv raise LinkOperationError naming bus-off, instead
    of being swallowed."""
    ch = f"busoff{next(_channels)}"
    bus, other = can.Bus(interface="virtual", channel=ch), can.Bus(interface="virtual", channel=ch)
    link = CanLink(bus)
    try:
        other.send(can.Message(arbitration_id=CAN_ERR_BUSOFF, is_error_frame=True, dlc=8,
                               data=bytes(8)))
        with pytest.raises(LinkOperationError, match="bus-off"):
            link.recv(1.0)
        assert link.error_frames == 1
    finally:
        link.close()
        bus.shutdown()
        other.shutdown()


def test_registry_opens_lazily_and_reports_unknown_names() -> None:
    """Validation Test Description: the registry opens a serial link on pyserial's loop://
    (a packet sent comes back), refuses an unknown kind naming the known ones, and wraps a
    port that cannot be opened as LinkInitializationError; parse_can_spec keeps colons in
    the channel."""
    with open_link("serial", port="loop://") as link:
        link.send(Ping(token=9, t_sent_ns=1))
        assert link.recv(1.0) == Ping(token=9, t_sent_ns=1)
    with pytest.raises(LinkInitializationError, match="expected one of"):
        open_link("ethernet")
    with pytest.raises(LinkInitializationError, match="Could not open serial port"):
        open_link("serial", port="/dev/no-such-port")
    assert parse_can_spec("serial:/dev/pts/3") == ("serial", "/dev/pts/3")
    with pytest.raises(LinkInitializationError, match="INTERFACE:CHANNEL"):
        parse_can_spec("can0")


def test_fault_schedule_is_reproducible_and_faults_are_caught() -> None:
    """Validation Test Description: over loop://, 500 pings through a wrapper that corrupts
    1 % of bytes and drops, duplicates and reorders 5 % each: two runs with the same seed
    deliver the identical token sequence; no delivered ping was corrupted (each token was
    sent); the receiver counts corrupt, dropped and out-of-order packets (all > 0)."""

    def run() -> tuple[list[int], DpuLink]:
        schedule = FaultSchedule(seed=42, p_corrupt_byte=0.01, p_drop=0.05, p_duplicate=0.05,
                                 p_reorder=0.05, directions=("tx",))
        link = FaultInjectingLink(SerialLink("loop://", poll_s=0.001), schedule)
        tokens = []
        for i in range(500):
            link.send(Ping(token=i, t_sent_ns=i))
            while (m := link.inner.recv(0.0)) is not None:
                tokens.append(m.token)
                assert m == Ping(token=m.token, t_sent_ns=m.token)
        link.close()
        return tokens, link.inner

    first, inner = run()
    second, _ = run()
    assert first == second
    assert set(first) <= set(range(500))
    assert inner.stats.corrupt > 0 and inner.stats.dropped > 0 and inner.stats.out_of_order > 0


def test_watchdog_expires_after_its_timeout() -> None:
    """Validation Test Description: a 1 s watchdog kicked at t = 5 s is not expired at
    t = 6 s exactly and is at t = 6 s + 1 ns (integer-ns arithmetic, exact)."""
    wd = Watchdog(timeout_ns=10**9, last_kick_ns=0)
    wd.kick(5 * 10**9)
    assert not wd.expired(6 * 10**9)
    assert wd.expired(6 * 10**9 + 1)


def test_supervised_link_declares_a_silent_peer_lost_and_reconnects() -> None:
    """Validation Test Description: a peer that never answers (the far end of a cut pty
    cable): recv(30 s) raises DpuLostError after the 0.3 s silence timeout (+0.3 s slack),
    having sent heartbeat pings; reconnect() opens a new link from the factory and counts it."""
    with PtyNullModem() as cable:
        cable.cut()
        peer = SerialLink(cable.port_b)
        sup = SupervisedLink(lambda: SerialLink(cable.port_a), silence_timeout_s=0.3,
                             ping_period_s=0.05)
        t0 = time.monotonic()
        with pytest.raises(DpuLostError):
            sup.recv(30.0)
        assert time.monotonic() - t0 < 0.6
        assert sup.stats.pings_sent >= 3
        sup.reconnect()
        assert sup.stats.reconnects == 1 and not sup.link.closed
        sup.close()
        peer.close()


def test_wait_for_dpu_is_not_kept_behind_by_late_pongs() -> None:
    """Validation Test Description: regression for issue_stale_pong (found in the
    orchestrator: sim-DPU starts that never completed). A DPU that starts with answers to
    three pings it received while starting (stale tokens) and then answers every ping at
    once: wait_for_dpu must skip the stale pongs and return within a few ping periods; the
    old code re-pinged on every stale pong and stayed one ping behind for ever."""
    with PtyNullModem() as cable:
        dpu = SerialLink(cable.port_b)
        stop = threading.Event()

        def serve() -> None:
            for token in (9001, 9002, 9003):
                dpu.send(Pong(token=token, t_ping_ns=0, t_dpu_ns=0))
            while not stop.is_set():
                msg = dpu.recv(0.05)
                if isinstance(msg, Ping):
                    dpu.send(Pong(token=msg.token, t_ping_ns=msg.t_sent_ns, t_dpu_ns=0))

        t = threading.Thread(target=serve, daemon=True)
        t.start()
        sup = SupervisedLink(lambda: SerialLink(cable.port_a), ping_period_s=0.2)
        try:
            t0 = time.monotonic()
            sup.wait_for_dpu(timeout=5.0)
            assert time.monotonic() - t0 < 1.0
            assert sup.stats.pings_sent <= 3
        finally:
            stop.set()
            t.join(timeout=2)
            sup.close()
            dpu.close()
