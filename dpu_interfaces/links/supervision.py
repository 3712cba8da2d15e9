"""Link supervision: heartbeat pings, a watchdog that declares the DPU lost after a silence,
reconnection, and counts and logs of dropped and corrupt packets.

``Watchdog`` is pure (time passed in, integer ns). ``SupervisedLink`` wraps a link made by a
factory: while the caller waits in ``recv`` it pings the DPU whenever nothing has arrived
for ``ping_period_s``, and raises ``DpuLostError`` once nothing at all has arrived for
``silence_timeout_s``. ``reconnect()`` closes the link and opens a fresh one from the factory.

The watchdog counts silence only while the harness listens: time spent elsewhere (rendering,
starting another camera's DPU) between two ``recv`` calls is not the DPU's silence, so on
coming back after more than a ping period the supervisor pings at once and moves the silence
clock on by the time it was away; silence while listening adds up over calls, so a dead DPU
behind short per-frame waits is still declared lost. ``wait_ready`` is the start-up
handshake: ping until the DPU's ``DpuStatus`` says READY (processor built and warm), under its
own time-out.

Assumptions and limitations: any packet from the DPU (telemetry, pong, status) counts as a sign
of life; the watchdog's resolution is the receive slice (``ping_period_s`` / 4 at most); the
round-trip time of the last pong is kept as ``last_rtt_ns`` (harness clock only).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass

from dpu_interfaces.links.base import DEFAULT_SEND_TIMEOUT_S, DpuLink, LinkStats
from dpu_interfaces.protocol import (
    CommandError,
    DpuState,
    DpuStatus,
    LinkError,
    LinkOperationError,
    LinkTimeoutError,
    Message,
    Ping,
    Pong,
)

__all__ = ["DpuLostError", "SupervisedLink", "SupervisorStats", "Watchdog"]

_log = logging.getLogger(__name__)


class DpuLostError(LinkTimeoutError):
    """The watchdog expired: the DPU has been silent for longer than its timeout."""

    def __init__(self, message: str, silence_s: float) -> None:
        super().__init__(message)
        self.silence_s = silence_s


@dataclass(slots=True)
class Watchdog:
    """Expires when ``kick`` has not been called for ``timeout_ns``."""

    timeout_ns: int
    last_kick_ns: int

    def kick(self, t_ns: int) -> None:
        self.last_kick_ns = t_ns

    def silence_ns(self, t_ns: int) -> int:
        return t_ns - self.last_kick_ns

    def expired(self, t_ns: int) -> bool:
        return self.silence_ns(t_ns) > self.timeout_ns


@dataclass(slots=True)
class SupervisorStats:
    pings_sent: int = 0
    pongs: int = 0
    reconnects: int = 0
    losses: int = 0  # times the watchdog fired
    last_rtt_ns: int | None = None
    command_errors: int = 0  # CommandError answers from the DPU
    last_status: DpuStatus | None = None


class SupervisedLink:
    """A link with a heartbeat and a watchdog; ``recv`` never outlives its timeout."""

    def __init__(
        self,
        link_factory: Callable[[], DpuLink],
        silence_timeout_s: float = 1.0,
        ping_period_s: float = 0.25,
        clock_ns: Callable[[], int] = time.monotonic_ns,
    ) -> None:
        if not 0.0 < ping_period_s < silence_timeout_s:
            raise ValueError(
                f"Need 0 < ping_period_s < silence_timeout_s, got {ping_period_s!r} and "
                f"{silence_timeout_s!r}"
            )
        self._factory = link_factory
        self._clock = clock_ns
        self.silence_timeout_s = silence_timeout_s
        self.ping_period_s = ping_period_s
        self.stats = SupervisorStats()
        self._token = 0
        self.link = link_factory()
        now = clock_ns()
        self.watchdog = Watchdog(int(silence_timeout_s * 1e9), now)
        self._last_tx_ping_ns = now
        self._last_listen_ns = now  # when a recv last polled the link

    @property
    def link_stats(self) -> LinkStats:
        return self.link.stats

    def send(self, message: Message, timeout: float = DEFAULT_SEND_TIMEOUT_S) -> None:
        self.link.send(message, timeout)

    def ping(self) -> None:
        self._token = (self._token + 1) & 0xFFFF_FFFF
        now = self._clock()
        self.link.send(Ping(token=self._token, t_sent_ns=now), timeout=self.ping_period_s)
        self._last_tx_ping_ns = now
        self.stats.pings_sent += 1

    def recv(self, timeout: float, accept: tuple[type, ...] | None = None) -> Message | None:
        """Next message of a type in ``accept`` (pongs to our pings are consumed here), None
        after ``timeout`` s, or ``DpuLostError`` when the watchdog expires first."""
        deadline = time.monotonic() + timeout
        slice_s = self.ping_period_s / 4
        now = self._clock()
        away_ns = now - self._last_listen_ns
        if away_ns > self.ping_period_s * 1e9:
            # We were away (rendering, starting another DPU): that time is not the DPU's
            # silence, so the watchdog's reference moves on by it (silence while listening
            # still adds up over several calls), and the DPU is pinged at once.
            self.watchdog.kick(min(now, self.watchdog.last_kick_ns + away_ns))
            self._last_tx_ping_ns = min(self._last_tx_ping_ns, now - int(self.ping_period_s * 1e9))
        try:
            return self._recv_listening(deadline, slice_s, accept)
        finally:
            self._last_listen_ns = self._clock()

    def _recv_listening(
        self, deadline: float, slice_s: float, accept: tuple[type, ...] | None
    ) -> Message | None:
        while True:
            now = self._clock()
            self._last_listen_ns = now
            if self.watchdog.expired(now):
                self.stats.losses += 1
                silence_s = self.watchdog.silence_ns(now) / 1e9
                msg = (
                    f"DPU lost: no packet for {silence_s:.3f} s (watchdog timeout "
                    f"{self.silence_timeout_s} s); link stats {self.link.stats}"
                )
                _log.error(msg)
                raise DpuLostError(msg, silence_s)
            quiet_ns = now - max(self.watchdog.last_kick_ns, self._last_tx_ping_ns)
            if quiet_ns >= self.ping_period_s * 1e9:
                try:
                    self.ping()
                except LinkError as err:  # a dead link shows up as silence, not here
                    _log.warning("Heartbeat ping failed: %s", err)
                    self._last_tx_ping_ns = now
            remaining = deadline - time.monotonic()
            if remaining <= 0.0:
                return None
            try:
                msg = self.link.recv(min(slice_s, remaining))
            except LinkTimeoutError:
                raise
            except LinkOperationError as err:  # e.g. CAN bus-off: the link recovers by itself;
                _log.warning("Link fault while waiting: %s", err)  # the watchdog decides
                time.sleep(min(slice_s, max(0.0, remaining)))
                continue
            if msg is None:
                continue
            self.watchdog.kick(self._clock())
            if self._consume(msg, accept):
                continue
            if accept is None or isinstance(msg, accept):
                return msg

    def _consume(self, msg: Message, accept: tuple[type, ...] | None) -> bool:
        """Book-keep pongs, status heartbeats and error answers; True when ``msg`` is
        the supervisor's own business and not asked for by ``accept``."""
        asked = accept is not None and isinstance(msg, accept)
        if isinstance(msg, Pong) and msg.token == self._token:
            self.stats.pongs += 1
            self.stats.last_rtt_ns = self._clock() - msg.t_ping_ns
            return not asked
        if isinstance(msg, DpuStatus):
            self.stats.last_status = msg
            return not asked
        if isinstance(msg, CommandError):
            self.stats.command_errors += 1
            _log.warning("The DPU rejected a telecommand: %s", msg)
            return not asked
        return False

    def _try_ping(self) -> bool:
        """A start-up ping; False (logged) where the link cannot send it yet."""
        try:
            self.ping()
        except LinkError as err:  # e.g. ISO-TP: no flow control while the DPU starts
            _log.info("DPU not answering yet: %s", err)
            return False
        return True

    def wait_ready(self, timeout: float) -> DpuStatus:
        """The start-up handshake: ping until a ``DpuStatus`` says READY or BUSY (processor
        built and warm). Raises ``LinkTimeoutError`` saying what was seen if ``timeout`` s
        pass first. The watchdog is restarted when the DPU is ready."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            self._try_ping()
            period_end = min(deadline, time.monotonic() + self.ping_period_s)
            while (left := period_end - time.monotonic()) > 0:
                msg = self.link.recv(left)
                if msg is None:
                    continue
                self._consume(msg, None)
                status = self.stats.last_status
                if status is not None and status.state != DpuState.STARTING:
                    self.watchdog.kick(self._clock())
                    self._last_listen_ns = self._clock()
                    return status
        status = self.stats.last_status
        seen = (
            "no packet at all" if self.link.stats.received == 0
            else f"{self.stats.pongs} pong(s), last status "
            f"{status.state.name if status else 'none'}"
        )
        raise LinkTimeoutError(
            f"The DPU did not report READY (DpuStatus: processor built and warm) within "
            f"{timeout} s; it sent {seen}"
        )

    def wait_for_dpu(self, timeout: float) -> int:
        """Ping until the DPU answers (e.g. after it was started); returns the round-trip
        time in ns. Raises ``LinkTimeoutError`` if no pong comes within ``timeout`` s."""
        deadline = time.monotonic() + timeout
        while time.monotonic() < deadline:
            if not self._try_ping():
                continue
            self.watchdog.kick(self._clock())
            # Wait out the ping period for *this* ping's pong: answers to earlier pings (sent
            # while the DPU was starting) arrive late, and re-pinging on each of them would
            # keep the exchange one ping behind for ever.
            period_end = min(deadline, time.monotonic() + self.ping_period_s)
            while (left := period_end - time.monotonic()) > 0:
                reply = self.link.recv(left, accept=(Pong,))
                if reply is not None and reply.token == self._token:
                    self.stats.pongs += 1
                    self.stats.last_rtt_ns = self._clock() - reply.t_ping_ns
                    return self.stats.last_rtt_ns
        raise LinkTimeoutError(f"The DPU did not answer a ping within {timeout} s")

    def request(self, message: Message, expect: type, timeout: float) -> Message:
        """Send ``message`` and wait for a reply of type ``expect``; raises on timeout/loss."""
        self.send(message, timeout)
        reply = self.recv(timeout, accept=(expect,))
        if reply is None:
            raise LinkTimeoutError(
                f"No {expect.__name__} within {timeout} s after {type(message).__name__}"
            )
        return reply

    def reconnect(self) -> None:
        """Close the link, open a new one from the factory, restart the watchdog."""
        try:
            self.link.close()
        except LinkError as err:
            _log.warning("Closing the old link failed: %s", err)
        self.link = self._factory()
        self.stats.reconnects += 1
        self.watchdog.kick(self._clock())
        _log.info("Link reconnected (%d reconnects)", self.stats.reconnects)

    def close(self) -> None:
        self.link.close()

    def __enter__(self) -> SupervisedLink:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
