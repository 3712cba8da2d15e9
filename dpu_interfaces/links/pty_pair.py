"""A pty null-modem cable: two pseudo-terminals joined by a forwarding thread.

Each end is the slave side of its own pty (``port_a``, ``port_b``: paths such as /dev/pts/5),
so both the harness and the simulated DPU open a real serial device with pyserial (or with
python-can's ``serial`` interface) exactly as they would an RS-422 adapter. This is what
socat or tty0tty do; it is written here because neither is installed on CI machines.
``cut()`` pulls the cable (bytes stop flowing both ways) without closing either end.

Assumptions and limitations: Linux/POSIX only; the slaves are put in raw mode before any byte
flows (no echo, no line editing); no baud-rate pacing (a pty moves bytes as fast as it can).
"""

from __future__ import annotations

import os
import select
import threading
import tty

from dpu_interfaces.protocol import LinkInitializationError

__all__ = ["PtyNullModem"]

_CHUNK = 65536


class PtyNullModem:
    """Two pty slave paths whose bytes are copied to each other until ``close()``."""

    def __init__(self) -> None:
        try:
            self._ma, self._sa = os.openpty()
            self._mb, self._sb = os.openpty()
        except OSError as err:
            raise LinkInitializationError(f"Could not open a pty pair: {err}") from err
        for fd in (self._sa, self._sb):
            tty.setraw(fd)
        self.port_a = os.ttyname(self._sa)
        self.port_b = os.ttyname(self._sb)
        self._stop = threading.Event()
        self._connected = threading.Event()
        self._connected.set()
        self._thread = threading.Thread(target=self._forward, name="pty-null-modem", daemon=True)
        self._thread.start()

    def cut(self) -> None:
        """Stop forwarding (bytes written meanwhile are discarded)."""
        self._connected.clear()

    def reconnect(self) -> None:
        self._connected.set()

    def _forward(self) -> None:
        peer = {self._ma: self._mb, self._mb: self._ma}
        while not self._stop.is_set():
            try:
                ready, _, _ = select.select(list(peer), [], [], 0.05)
                for fd in ready:
                    data = os.read(fd, _CHUNK)
                    if data and self._connected.is_set():
                        os.write(peer[fd], data)
            except OSError:
                if self._stop.is_set():
                    return
                self._stop.wait(0.01)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=1.0)
        for fd in (self._ma, self._mb, self._sa, self._sb):
            try:
                os.close(fd)
            except OSError:
                pass

    def __enter__(self) -> PtyNullModem:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
