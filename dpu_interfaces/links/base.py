"""The abstract DPU link: public ``send``/``recv`` with timeouts and filtering, as python-can's
``BusABC`` (``can/bus.py``); each backend writes only ``_send_packet`` and ``_recv_internal``.

The base numbers outgoing packets (CCSDS 14-bit sequence count) and watches the incoming
count: a gap is counted and logged as dropped packets, a step backwards as duplicated or
reordered ones. Corrupt packets are counted by the backends (``LinkStats.corrupt``).

Assumptions and limitations: one peer per link; every blocking call takes a finite timeout
(``None`` is refused), so the harness cannot block forever on a dead link.
"""

from __future__ import annotations

import logging
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass
from types import TracebackType

from dpu_interfaces.protocol import (
    SEQ_COUNT_MODULO,
    DecodedPacket,
    LinkOperationError,
    Message,
    encode_packet,
)

__all__ = ["DEFAULT_SEND_TIMEOUT_S", "DpuLink", "LinkStats"]

DEFAULT_SEND_TIMEOUT_S = 1.0
_log = logging.getLogger(__name__)


@dataclass(slots=True)
class LinkStats:
    """Running counts of one link (mutable counters, not a message)."""

    sent: int = 0
    received: int = 0
    corrupt: int = 0  # packets or frames rejected by CRC, length or field checks
    dropped: int = 0  # packets missing from the incoming sequence count
    out_of_order: int = 0  # packets whose sequence count went backwards (duplicate/reorder)
    filtered: int = 0  # good packets discarded by a recv() type filter


def _check_timeout(timeout: float, what: str) -> float:
    if timeout is None or not timeout >= 0.0:
        raise ValueError(f"{what} needs a finite timeout >= 0 s, got {timeout!r}")
    return float(timeout)


class DpuLink(ABC):
    """A packet link to (or from) a DPU. Use as a context manager or call ``close()``."""

    def __init__(self) -> None:
        self.stats = LinkStats()
        self._tx_seq = 0
        self._rx_seq: int | None = None
        self._closed = False

    # -- public API: checks, then calls the backend --------------------------------------
    def send(self, message: Message, timeout: float = DEFAULT_SEND_TIMEOUT_S) -> None:
        """Encode ``message`` as the next packet and send it within ``timeout`` seconds."""
        self._check_open()
        packet = encode_packet(message, seq_count=self._tx_seq)
        # Numbered per attempt: a failed send may have left part of the packet on the medium.
        self._tx_seq = (self._tx_seq + 1) % SEQ_COUNT_MODULO
        self._send_packet(packet, _check_timeout(timeout, "send()"))
        self.stats.sent += 1

    def recv(
        self, timeout: float, accept: tuple[type, ...] | None = None
    ) -> Message | None:
        """The next message (of a type in ``accept``, if given), or None after ``timeout`` s."""
        packet = self.recv_packet(timeout, accept)
        return None if packet is None else packet.message

    def recv_packet(
        self, timeout: float, accept: tuple[type, ...] | None = None
    ) -> DecodedPacket | None:
        """As ``recv`` but returns the decoded packet (message, sequence count, raw bytes)."""
        self._check_open()
        deadline = time.monotonic() + _check_timeout(timeout, "recv()")
        while True:
            remaining = max(0.0, deadline - time.monotonic())
            packet = self._recv_internal(remaining)
            if packet is not None:
                self._track_sequence(packet.seq_count)
                self.stats.received += 1
                if accept is None or isinstance(packet.message, accept):
                    return packet
                self.stats.filtered += 1
            if time.monotonic() >= deadline:
                return None

    def close(self) -> None:
        """Release the port or bus; idempotent."""
        if not self._closed:
            self._closed = True
            self._close_internal()

    @property
    def closed(self) -> bool:
        return self._closed

    def __enter__(self) -> DpuLink:
        return self

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.close()

    # -- backend hooks --------------------------------------------------------------------
    @abstractmethod
    def _send_packet(self, packet: bytes, timeout: float) -> None:
        """Put one whole packet on the medium or raise a LinkError."""

    @abstractmethod
    def _recv_internal(self, timeout: float) -> DecodedPacket | None:
        """Wait at most ``timeout`` s for one CRC-checked, decoded packet."""

    @abstractmethod
    def _close_internal(self) -> None:
        """Release the medium."""

    # -- helpers --------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise LinkOperationError(f"{type(self).__name__} is closed; open a new link")

    def _track_sequence(self, seq: int) -> None:
        if self._rx_seq is not None:
            gap = (seq - self._rx_seq - 1) % SEQ_COUNT_MODULO
            if 0 < gap < SEQ_COUNT_MODULO // 2:
                self.stats.dropped += gap
                _log.warning(
                    "%s: %d packet(s) missing before sequence count %d (expected %d)",
                    type(self).__name__,
                    gap,
                    seq,
                    (self._rx_seq + 1) % SEQ_COUNT_MODULO,
                )
            elif gap:
                self.stats.out_of_order += 1
                _log.warning(
                    "%s: sequence count went back from %d to %d (duplicate or reordered)",
                    type(self).__name__,
                    self._rx_seq,
                    seq,
                )
                return
        self._rx_seq = seq
