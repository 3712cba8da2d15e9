"""Serial (RS-422 / pty) backend: sync-marker framing over pyserial.

Each packet goes out as ``ASM + packet``; incoming bytes go through one ``StreamDecoder``,
which resynchronises after garbage, bad CRCs and bad lengths and counts what it dropped.

Assumptions and limitations: ``port`` is anything ``serial.serial_for_url`` opens (a device
path, ``loop://``, ``socket://``); the read poll period bounds how late a timeout can fire
(default 20 ms); baud rate is the adapter's business (a pty ignores it).
"""

from __future__ import annotations

import collections
import time

import serial

from dpu_interfaces.links.base import DpuLink
from dpu_interfaces.protocol import (
    DecodedPacket,
    LinkInitializationError,
    LinkOperationError,
    LinkTimeoutError,
    StreamDecoder,
    frame,
)

__all__ = ["SerialLink"]


class SerialLink(DpuLink):
    """A DPU link over a serial port."""

    def __init__(
        self,
        port: str,
        baudrate: int = 921_600,
        poll_s: float = 0.02,
        write_timeout_s: float = 1.0,
    ) -> None:
        super().__init__()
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
        self._write_timeout_s = write_timeout_s
        self._decoder = StreamDecoder()
        self._pending: collections.deque[DecodedPacket] = collections.deque()
        self._corrupt_seen = 0

    @property
    def decoder(self) -> StreamDecoder:
        return self._decoder

    def _send_packet(self, packet: bytes, timeout: float) -> None:
        try:
            if timeout != self._write_timeout_s:
                self._ser.write_timeout = self._write_timeout_s = max(timeout, 1e-3)
            self._ser.write(frame(packet))
        except serial.SerialTimeoutException as err:
            raise LinkTimeoutError(
                f"Writing {len(packet) + 4} bytes to {self.port} took longer than {timeout} s"
            ) from err
        except (serial.SerialException, OSError) as err:
            raise LinkOperationError(f"Writing to {self.port} failed: {err}") from err

    def _recv_internal(self, timeout: float) -> DecodedPacket | None:
        deadline = time.monotonic() + timeout
        while not self._pending:
            try:
                data = self._ser.read(1)
                if data and self._ser.in_waiting:
                    data += self._ser.read(self._ser.in_waiting)
            except (serial.SerialException, OSError) as err:
                raise LinkOperationError(f"Reading from {self.port} failed: {err}") from err
            if data:
                self._pending.extend(self._decoder.feed(data))
                corrupt = self._decoder.stats.corrupt
                self.stats.corrupt += corrupt - self._corrupt_seen
                self._corrupt_seen = corrupt
            if not self._pending and time.monotonic() >= deadline:
                return None
        return self._pending.popleft()

    def _close_internal(self) -> None:
        self._ser.close()
