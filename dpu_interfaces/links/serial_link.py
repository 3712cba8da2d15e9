"""Serial (RS-422 / pty) backend: sync-marker framing over pyserial.

Each packet goes out framed by its codec (``ASM + packet`` for ``ccsds`` and ``pus``); incoming
bytes go through the codec's stream decoder (``StreamDecoder`` for those two),
which resynchronises after garbage, bad CRCs and bad lengths and counts what it dropped. A
partial packet is dropped once no byte has come for ``inter_byte_timeout_s`` after the time its
missing bytes take at ``baudrate`` (``StreamDecoder``), so a truncated packet never holds back
the ones after it.

Assumptions and limitations: ``port`` is anything ``serial.serial_for_url`` opens (a device
path, ``loop://``, ``socket://``); the read poll period (default 20 ms) bounds how late a
``recv`` timeout can fire, but is cut short to end at a waiting partial packet's stale
deadline, so that one is dropped on time (the OS wakes the read ~0.1–0.3 ms after it);
baud rate is the adapter's business (a pty ignores it).
"""

from __future__ import annotations

import collections
import time

import serial

from dpu_interfaces.codecs import DEFAULT_CODEC, Codec, StreamDecoding
from dpu_interfaces.links.base import DpuLink
from dpu_interfaces.protocol import (
    LinkInitializationError,
    LinkOperationError,
    LinkTimeoutError,
    Received,
)

__all__ = ["DEFAULT_INTER_BYTE_TIMEOUT_S", "SerialLink"]

# Long against a USB-serial adapter's 16 ms latency timer and a loaded machine's scheduling
# (a pty forwarder thread), short against the 5 s watchdog.
DEFAULT_INTER_BYTE_TIMEOUT_S = 0.2
_BITS_PER_BYTE = 10  # 8N1: start + 8 data + stop


class SerialLink(DpuLink):
    """A DPU link over a serial port."""

    def __init__(
        self,
        port: str,
        baudrate: int = 921_600,
        poll_s: float = 0.02,
        write_timeout_s: float = 1.0,
        inter_byte_timeout_s: float = DEFAULT_INTER_BYTE_TIMEOUT_S,
        codec: Codec | str = DEFAULT_CODEC,
    ) -> None:
        super().__init__(codec=codec)
        if not poll_s > 0.0 or not write_timeout_s > 0.0:
            raise LinkInitializationError(
                f"poll_s and write_timeout_s must be > 0 s, got {poll_s!r} and "
                f"{write_timeout_s!r}"
            )
        try:
            self._ser = serial.serial_for_url(
                port, baudrate=baudrate, timeout=poll_s, write_timeout=write_timeout_s
            )
        except (serial.SerialException, ValueError) as err:
            raise LinkInitializationError(
                f"Could not open serial port {port!r} at {baudrate} Bd: {err}"
            ) from err
        self.port = port
        self._poll_s = poll_s
        self._write_timeout_s = write_timeout_s
        self._decoder = self.codec.stream_decoder(
            inter_byte_timeout_s, byte_time_s=_BITS_PER_BYTE / baudrate
        )
        self._pending: collections.deque[Received] = collections.deque()
        self._seen = (0, 0, 0)  # decoder's corrupt, foreign-APID, idle counts already copied

    @classmethod
    def on_port(
        cls, port: str, *, role: str, codec: Codec | str = DEFAULT_CODEC,
        log_path: str | None = None,
    ) -> SerialLink:
        return cls(port, codec=codec)

    @property
    def decoder(self) -> StreamDecoding:
        return self._decoder

    def _send_packet(self, packet: bytes, timeout: float) -> None:
        try:
            if timeout != self._write_timeout_s:
                self._ser.write_timeout = self._write_timeout_s = max(timeout, 1e-3)
            self._ser.write(self.codec.frame(packet))
        except serial.SerialTimeoutException as err:
            raise LinkTimeoutError(
                f"Writing {len(packet) + 4} bytes to {self.port} took longer than {timeout} s"
            ) from err
        except (serial.SerialException, OSError) as err:
            raise LinkOperationError(f"Writing to {self.port} failed: {err}") from err

    def _recv_internal(self, timeout: float) -> Received | None:
        deadline = time.monotonic() + timeout
        while not self._pending:
            self._size_read_timeout()
            try:
                data = self._ser.read(1)
                if data and self._ser.in_waiting:
                    data += self._ser.read(self._ser.in_waiting)
            except (serial.SerialException, OSError) as err:
                raise LinkOperationError(f"Reading from {self.port} failed: {err}") from err
            if data or self._decoder.buffered:  # an empty feed lets a stale partial expire
                self._pending.extend(self._decoder.feed(data))
                self._copy_decoder_counts()
            if not self._pending and time.monotonic() >= deadline:
                return None
        return self._pending.popleft()

    def _size_read_timeout(self) -> None:
        """One poll period, cut short to end at the moment a waiting partial packet goes
        stale: without this the stale packet was dropped up to a poll period late (20 ms),
        holding back the good packet behind it as long."""
        wait = self._poll_s
        expires = self._decoder.expires_at_s
        if expires is not None:
            # To the deadline itself: the decoder drops at ``now >= expires``; a read that
            # returns early only loops once more with the few microseconds left.
            wait = min(wait, max(expires - time.monotonic(), 0.0))
        if wait != self._ser.timeout:  # pyserial reconfigures the port on every set
            self._ser.timeout = wait

    def _copy_decoder_counts(self) -> None:
        d = self._decoder.stats
        now = (d.corrupt, d.foreign_apid, d.idle_packets)
        self.stats.corrupt += now[0] - self._seen[0]
        self.stats.foreign_apid += now[1] - self._seen[1]
        self.stats.idle_packets += now[2] - self._seen[2]
        self._seen = now

    def _close_internal(self) -> None:
        self._ser.close()
