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
_MAX_PENDING = 1 << 20  # bytes queued per direction before the reader side stops reading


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
        # Each direction has its own queue and the masters are non-blocking, so one end that
        # is not being read cannot stop bytes flowing the other way (as with a real cable; a
        # blocking write here once deadlocked a writer whose peer's answers were not read).
        peer = {self._ma: self._mb, self._mb: self._ma}
        pending: dict[int, bytearray] = {self._ma: bytearray(), self._mb: bytearray()}
        for fd in peer:
            os.set_blocking(fd, False)
        while not self._stop.is_set():
            try:
                readable = [fd for fd in peer if len(pending[peer[fd]]) < _MAX_PENDING]
                writable = [fd for fd in peer if pending[fd]]
                ready_r, ready_w, _ = select.select(readable, writable, [], 0.05)
                for fd in ready_r:
                    try:
                        data = os.read(fd, _CHUNK)
                    except BlockingIOError:
                        continue
                    if data and self._connected.is_set():
                        pending[peer[fd]] += data
                for fd in ready_w:
                    try:
                        n = os.write(fd, pending[fd])
                    except BlockingIOError:
                        continue
                    del pending[fd][:n]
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
