"""The abstract DPU link: public ``send``/``recv`` with timeouts and filtering, as python-can's
``BusABC`` (``can/bus.py``); each backend writes only ``_send_packet`` and ``_recv_internal``.

A link is a transport: it moves the packets that its codec (``dpu_interfaces.codecs``; the
``ccsds`` one unless told) makes of messages, and never looks inside them.

The base numbers outgoing packets (CCSDS 14-bit sequence count) and watches the incoming
count (``sequence.SequenceTracker``): a gap is counted as dropped packets, a late packet as
out of order, a duplicate is counted and discarded, and a restart of the peer (a new
``DpuStatus.boot_id``, or a count that jumps) rebases the count instead of reading as
thousands of lost packets. Packets of another APID, and idle packets, are counted and ignored.
Corrupt packets are counted by the backends (``LinkStats.corrupt``); transport-level errors
(ISO-TP) apart from them (``LinkStats.transport_errors``), since they are not lost packets.

Assumptions and limitations: one peer per link; every blocking call takes a finite timeout
(``None`` is refused), so the harness cannot block forever on a dead link. ``send`` may be
called from several threads (a lock numbers and writes each packet whole); ``recv`` from one.
"""

from __future__ import annotations

import logging
import threading
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from types import TracebackType

from dpu_interfaces.codecs import DEFAULT_CODEC, Codec, make_codec
from dpu_interfaces.links.sequence import SequenceTracker, SeqVerdict
from dpu_interfaces.protocol import (
    APID_DPU,
    APID_IDLE,
    DpuStatus,
    LinkInitializationError,
    LinkOperationError,
    Message,
    Received,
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
    out_of_order: int = 0  # packets that arrived after a later one (delivered)
    filtered: int = 0  # good packets discarded by a recv() type filter
    duplicates: int = 0  # packets whose sequence count was just seen (discarded)
    seq_resets: int = 0  # times the peer's count restarted (restart seen or inferred)
    peer_restarts: int = 0  # of which announced by a new DpuStatus.boot_id
    foreign_apid: int = 0  # packets of another APID (ignored)
    idle_packets: int = 0  # idle packets, APID 0x7FF (ignored)
    transport_errors: int = 0  # ISO-TP / CAN frame errors: not packets, not counted as lost
    link_events: list[str] = field(default_factory=list)  # e.g. bus-off and its recovery


def _check_timeout(timeout: float, what: str) -> float:
    if timeout is None or not timeout >= 0.0:
        raise ValueError(f"{what} needs a finite timeout >= 0 s, got {timeout!r}")
    return float(timeout)


class DpuLink(ABC):
    """A packet link to (or from) a DPU. Use as a context manager or call ``close()``."""

    def __init__(self, apid: int = APID_DPU, codec: Codec | str = DEFAULT_CODEC) -> None:
        self.stats = LinkStats()
        self.apid = apid
        self.codec = make_codec(codec, apid=apid)
        self._tx_seq = 0
        self._tx_lock = threading.Lock()
        self._rx_seq = SequenceTracker(self.codec.seq_modulo)
        self._boot_id: int | None = None
        self._closed = False

    # -- public API: checks, then calls the backend --------------------------------------
    def send(self, message: Message, timeout: float = DEFAULT_SEND_TIMEOUT_S) -> None:
        """Encode ``message`` as the next packet and send it within ``timeout`` seconds."""
        self._check_open()
        timeout = _check_timeout(timeout, "send()")
        with self._tx_lock:
            packet = self.codec.encode(message, seq_count=self._tx_seq)
            # Numbered per attempt: a failed send may have left part of the packet on the medium.
            self._tx_seq = (self._tx_seq + 1) % self.codec.seq_modulo
            self._send_packet(packet, timeout)
            self.stats.sent += 1

    def recv(
        self, timeout: float, accept: tuple[type, ...] | None = None
    ) -> Message | None:
        """The next message (of a type in ``accept``, if given), or None after ``timeout`` s."""
        packet = self.recv_packet(timeout, accept)
        return None if packet is None else packet.message

    def recv_packet(
        self, timeout: float, accept: tuple[type, ...] | None = None
    ) -> Received | None:
        """As ``recv`` but returns the decoded packet (message, sequence count, raw bytes)."""
        self._check_open()
        deadline = time.monotonic() + _check_timeout(timeout, "recv()")
        while True:
            remaining = max(0.0, deadline - time.monotonic())
            packet = self._recv_internal(remaining)
            if packet is not None and self._admit(packet):
                self.stats.received += 1
                if accept is None or isinstance(packet.message, accept):
                    return packet
                self.stats.filtered += 1
            if time.monotonic() >= deadline:
                return None

    @classmethod
    def on_port(
        cls, port: str, *, role: str, codec: Codec | str = DEFAULT_CODEC,
        log_path: str | None = None,
    ) -> DpuLink:
        """This transport on one end of a pty null modem (``dpu_interfaces.links.pty_pair``):
        how the harness (``role="harness"``) and the sim-DPU process (``role="dpu"``) open a
        transport they know only by name. A transport that cannot run over a serial port
        leaves this out."""
        raise LinkInitializationError(
            f"The transport {cls.__name__} cannot be opened on a port ({port!r}) by name"
        )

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
    def _recv_internal(self, timeout: float) -> Received | None:
        """Wait at most ``timeout`` s for one CRC-checked, decoded packet."""

    @abstractmethod
    def _close_internal(self) -> None:
        """Release the medium."""

    # -- helpers --------------------------------------------------------------------------
    def _check_open(self) -> None:
        if self._closed:
            raise LinkOperationError(f"{type(self).__name__} is closed; open a new link")

    def _admit(self, packet: Received) -> bool:
        """Sequence and APID accounting; False for a packet to be ignored."""
        if packet.apid is not None and packet.apid != self.apid:
            if packet.apid == APID_IDLE:
                self.stats.idle_packets += 1
            else:
                self.stats.foreign_apid += 1
            return False
        if packet.seq_count is None:  # a codec without a count: nothing to account
            return True
        msg = packet.message
        tracker = self._rx_seq
        verdict: SeqVerdict | None = None
        if isinstance(msg, DpuStatus) and msg.boot_id != self._boot_id:
            if self._boot_id is not None:
                self.stats.peer_restarts += 1
                self.stats.seq_resets += 1
                _log.warning(
                    "%s: the peer restarted (boot id %08x → %08x); sequence count rebased at %d",
                    type(self).__name__, self._boot_id, msg.boot_id, packet.seq_count,
                )
                tracker.rebase(packet.seq_count)
                verdict = SeqVerdict.IN_ORDER
            self._boot_id = msg.boot_id
        if verdict is None:
            verdict = tracker.observe(packet.seq_count)
        s = self.stats
        s.dropped, s.out_of_order, s.duplicates = (
            tracker.dropped, tracker.out_of_order, tracker.duplicates
        )
        if verdict is SeqVerdict.RESET:
            s.seq_resets += 1
            _log.warning(
                "%s: sequence count jumped to %d: the peer restarted its count; rebased",
                type(self).__name__, packet.seq_count,
            )
        elif verdict is SeqVerdict.GAP:
            _log.warning(
                "%s: packet(s) missing before sequence count %d", type(self).__name__,
                packet.seq_count,
            )
        return verdict is not SeqVerdict.DUPLICATE
