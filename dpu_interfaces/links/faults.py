"""Fault injection: a link wrapper that corrupts, drops, duplicates, reorders, delays and
goes silent on a seeded, reproducible schedule (for tests and for campaigns).

Faults are applied to whole packets on the way out (``send``) and on the way in (``recv``),
before the receiving side's CRC: a corrupted outgoing packet is rejected by the peer's
decoder, a corrupted incoming one by the codec's ``decode`` here, and both are counted as corrupt.

Assumptions and limitations: the schedule is indexed by packet count per direction, not by
wall time, so a run with the same seed and traffic sees the same faults; the delay blocks the
caller (a delayed packet is not overtaken); silence windows are half-open [start, stop).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from dpu_interfaces.links.base import DpuLink
from dpu_interfaces.protocol import ProtocolError, Received

__all__ = ["FaultInjectingLink", "FaultSchedule", "corrupt_bytes"]


@dataclass(frozen=True, slots=True)
class FaultSchedule:
    """Probabilities per packet (and per byte for corruption) and silence windows."""

    seed: int
    p_corrupt_byte: float = 0.0  # [-] per byte
    p_drop: float = 0.0  # [-] per packet
    p_duplicate: float = 0.0  # [-] per packet
    p_reorder: float = 0.0  # [-] per packet: held back and sent after the next one
    delay_s: float = 0.0  # [s] added before every packet
    silent_windows: tuple[tuple[int, int], ...] = ()  # [packet index) ranges sent as nothing
    directions: tuple[str, ...] = ("tx", "rx")

    def __post_init__(self) -> None:
        for name in ("p_corrupt_byte", "p_drop", "p_duplicate", "p_reorder"):
            p = getattr(self, name)
            if not 0.0 <= p <= 1.0:
                raise ValueError(f"FaultSchedule.{name} must be in [0, 1], got {p!r}")
        if not self.delay_s >= 0.0:
            raise ValueError(f"FaultSchedule.delay_s must be >= 0 s, got {self.delay_s!r}")
        for w in self.silent_windows:
            if len(w) != 2 or not 0 <= w[0] <= w[1]:
                raise ValueError(f"A silent window is (start, stop) with 0 <= start <= stop, "
                                 f"got {w!r}")
        if not set(self.directions) <= {"tx", "rx"}:
            raise ValueError(f"directions must be 'tx' and/or 'rx', got {self.directions!r}")


def corrupt_bytes(data: bytes, p: float, rng: np.random.Generator) -> bytes:
    """``data`` with each byte replaced, with probability ``p``, by a different random byte."""
    if p <= 0.0:
        return data
    arr = np.frombuffer(data, dtype=np.uint8).copy()
    hit = rng.random(arr.size) < p
    arr[hit] ^= rng.integers(1, 256, size=int(hit.sum()), dtype=np.uint8)
    return arr.tobytes()


class _Direction:
    """The fault state of one direction: its own generator, packet index and held packet."""

    def __init__(self, schedule: FaultSchedule, rng: np.random.Generator) -> None:
        self.s, self.rng, self.index = schedule, rng, 0
        self.held: bytes | None = None

    def apply(self, packet: bytes) -> list[bytes]:
        """The packets to deliver (in order) in place of ``packet``."""
        s, rng = self.s, self.rng
        i, self.index = self.index, self.index + 1
        if any(a <= i < b for a, b in s.silent_windows) or rng.random() < s.p_drop:
            return []
        packet = corrupt_bytes(packet, s.p_corrupt_byte, rng)
        out = [packet, packet] if rng.random() < s.p_duplicate else [packet]
        if self.held is not None:
            out.append(self.held)
            self.held = None
        elif rng.random() < s.p_reorder:
            self.held, out = out[0], out[1:]
        return out


class FaultInjectingLink(DpuLink):
    """Wraps another link; faults per ``schedule``. Counts what it did in ``injected``."""

    def __init__(self, inner: DpuLink, schedule: FaultSchedule) -> None:
        super().__init__(inner.apid, inner.codec)
        self.inner, self.schedule = inner, schedule
        tx_rng, rx_rng = np.random.default_rng(schedule.seed).spawn(2)
        self._tx = _Direction(schedule, tx_rng) if "tx" in schedule.directions else None
        self._rx = _Direction(schedule, rx_rng) if "rx" in schedule.directions else None
        self._rx_queue: list[bytes] = []

    def _send_packet(self, packet: bytes, timeout: float) -> None:
        if self._tx is None:
            self.inner._send_packet(packet, timeout)
            return
        if self.schedule.delay_s:
            time.sleep(self.schedule.delay_s)
        for p in self._tx.apply(packet):
            self.inner._send_packet(p, timeout)

    def _recv_internal(self, timeout: float) -> Received | None:
        deadline = time.monotonic() + timeout
        while not self._rx_queue:
            packet = self.inner._recv_internal(max(0.0, deadline - time.monotonic()))
            if packet is not None:
                if self._rx is None:
                    return packet
                self._rx_queue.extend(self._rx.apply(packet.raw))
            if not self._rx_queue and time.monotonic() >= deadline:
                return None
        if self.schedule.delay_s:
            time.sleep(self.schedule.delay_s)
        raw = self._rx_queue.pop(0)
        try:
            return self.codec.decode(raw)
        except ProtocolError:
            self.stats.corrupt += 1
            return None

    def _close_internal(self) -> None:
        self.inner.close()
