"""Round-trip latency (median, p99) and one-way throughput of the DPU links.

Paths: pyserial over a pty null modem (the ``ccsds`` codec, and the ``pus`` one); ISO-TP over
python-can's ``virtual`` bus; ISO-TP over python-can's ``serial`` interface on a pty null
modem. A thread on the far end answers each
Ping with a Pong (round trip) and counts telemetry packets (throughput). Writes
benchmarks/results/link_latency.json.

Assumptions and limitations: both ends in one process (GIL shared with the echo thread), so
the figures are an upper bound on what the link code costs, not the RS-422/CAN wire time.
"""

from __future__ import annotations

import json
import threading
import time
from collections.abc import Callable
from pathlib import Path

import can
import numpy as np

from dpu_interfaces.links.base import DpuLink
from dpu_interfaces.links.can_link import CanLink
from dpu_interfaces.links.pty_pair import PtyNullModem
from dpu_interfaces.links.serial_link import SerialLink
from dpu_interfaces.protocol import messages as m

N_RTT = 300
N_THROUGHPUT = 300
OUT = Path(__file__).resolve().parent / "results" / "link_latency.json"


def _telemetry(i: int) -> m.Telemetry:
    stars = tuple(m.LockedStar(1000 + k, 10.0 * k, 5.0 * k, 100.0) for k in range(8))
    return m.Telemetry(i, i, 1000, 2.0, m.DpuMode.TRACK, m.LockState.FULL_LOCK,
                       (0.0, 0.0, 0.0, 1.0), True, stars)


def _measure(name: str, make: Callable[[], tuple[DpuLink, DpuLink, Callable[[], None]]]) -> dict:
    a, b, cleanup = make()
    stop = threading.Event()
    received = [0]

    def far_end() -> None:
        while not stop.is_set():
            msg = b.recv(0.05)
            if isinstance(msg, m.Ping):
                b.send(m.Pong(msg.token, msg.t_sent_ns, 0))
            elif isinstance(msg, m.Telemetry):
                received[0] += 1

    th = threading.Thread(target=far_end, daemon=True)
    th.start()
    rtt_us = []
    for i in range(N_RTT):
        t0 = time.perf_counter_ns()
        a.send(m.Ping(i, t0))
        reply = a.recv(2.0, accept=(m.Pong,))
        assert reply is not None and reply.token == i, f"{name}: lost pong {i}"
        rtt_us.append((time.perf_counter_ns() - t0) / 1e3)
    size = len(a.codec.encode(_telemetry(0), 0))
    t0 = time.perf_counter()
    for i in range(N_THROUGHPUT):
        a.send(_telemetry(i), timeout=2.0)
    while received[0] < N_THROUGHPUT and time.perf_counter() - t0 < 30.0:
        time.sleep(0.001)
    dt = time.perf_counter() - t0
    stop.set()
    th.join(2.0)
    a.close()
    b.close()
    cleanup()
    return {
        "path": name,
        "rtt_median_us": float(np.median(rtt_us)),
        "rtt_p99_us": float(np.percentile(rtt_us, 99)),
        "packets_per_s": received[0] / dt,
        "payload_kB_per_s": received[0] * size / dt / 1e3,
        "packet_bytes": size,
        "delivered": received[0],
    }


def _pty_serial(codec: str = "ccsds") -> tuple[DpuLink, DpuLink, Callable[[], None]]:
    cable = PtyNullModem()
    return SerialLink(cable.port_a, codec=codec), SerialLink(cable.port_b, codec=codec), cable.close


def _can_virtual() -> tuple[DpuLink, DpuLink, Callable[[], None]]:
    buses = [can.Bus(interface="virtual", channel="bench") for _ in range(2)]
    a = CanLink(buses[0], tx_id=0x6D0, rx_id=0x6D1)
    b = CanLink(buses[1], tx_id=0x6D1, rx_id=0x6D0)
    return a, b, lambda: [bus.shutdown() for bus in buses]


def _can_serial_pty() -> tuple[DpuLink, DpuLink, Callable[[], None]]:
    cable = PtyNullModem()
    a = CanLink(interface="serial", channel=cable.port_a, tx_id=0x6D0, rx_id=0x6D1)
    b = CanLink(interface="serial", channel=cable.port_b, tx_id=0x6D1, rx_id=0x6D0)
    return a, b, cable.close


def main() -> None:
    rows = [
        _measure("serial (pyserial, pty null modem)", _pty_serial),
        _measure("serial, pus codec (PUS-C)", lambda: _pty_serial("pus")),
        _measure("CAN ISO-TP (python-can virtual)", _can_virtual),
        _measure("CAN ISO-TP (python-can serial, pty)", _can_serial_pty),
    ]
    print(f"{'path':38s} {'RTT med µs':>11s} {'RTT p99 µs':>11s} {'pkt/s':>8s} {'kB/s':>8s}")
    for r in rows:
        print(f"{r['path']:38s} {r['rtt_median_us']:11.0f} {r['rtt_p99_us']:11.0f} "
              f"{r['packets_per_s']:8.0f} {r['payload_kB_per_s']:8.1f}")
    OUT.parent.mkdir(parents=True, exist_ok=True)
    OUT.write_text(json.dumps({"n_rtt": N_RTT, "n_throughput": N_THROUGHPUT, "rows": rows},
                              indent=2))


if __name__ == "__main__":
    main()
