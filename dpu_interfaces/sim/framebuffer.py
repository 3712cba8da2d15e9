"""Shared-memory frame buffer: the stand-in for the HDMI cable between harness and sim DPU.

The harness ``write``s (frame id, t_mid_ns, image); the simulated DPU process ``attach``es
by name and ``read``s the latest frame or ``wait_for`` a given id. A sequence lock (even =
stable, odd = being written; Lamport 1977) lets the reader copy without a cross-process lock:
it retries when the counter changed during its copy.

Layout (native byte order, it never leaves the machine): u64 sequence, u64 frame id,
i64 t_mid_ns, u32 height, u32 width, 8-byte numpy dtype string, then the image bytes.

Assumptions and limitations: one writer; the shape and dtype are fixed at creation; the
seqlock relies on the x86/ARM64 store order seen through the GIL (no explicit fences from
Python); in Python < 3.13 an attaching process unregisters the segment from its resource
tracker so that it does not unlink the creator's memory on exit.
"""

from __future__ import annotations

import struct
import sys
import time
from multiprocessing import resource_tracker, shared_memory

import numpy as np

__all__ = ["FrameBufferError", "SharedFrameBuffer"]

_HEADER = struct.Struct("=QQqII8s")
_SEQ = struct.Struct("=Q")


class FrameBufferError(RuntimeError):
    """A frame buffer that cannot be created, attached or read as asked."""


class SharedFrameBuffer:
    """A named shared-memory slot holding the frame now on display."""

    def __init__(self, shm: shared_memory.SharedMemory, owner: bool) -> None:
        self._shm, self._owner = shm, owner
        _, _, _, h, w, dt = _HEADER.unpack_from(shm.buf, 0)
        self.shape = (h, w)
        self.dtype = np.dtype(dt.rstrip(b"\0").decode())
        self._image = np.ndarray(self.shape, self.dtype, buffer=shm.buf, offset=_HEADER.size)

    @classmethod
    def create(cls, name: str | None, shape: tuple[int, int], dtype: str = "uint16"):
        h, w = shape
        dt = np.dtype(dtype)
        if h < 1 or w < 1:
            raise FrameBufferError(f"Frame shape must be positive, got {shape!r}")
        try:
            shm = shared_memory.SharedMemory(
                name=name, create=True, size=_HEADER.size + h * w * dt.itemsize
            )
        except (FileExistsError, OSError, ValueError) as err:
            raise FrameBufferError(f"Cannot create shared frame buffer {name!r}: {err}") from err
        _HEADER.pack_into(shm.buf, 0, 0, 0, 0, h, w, dt.str.encode())
        return cls(shm, owner=True)

    @classmethod
    def attach(cls, name: str) -> SharedFrameBuffer:
        try:
            shm = shared_memory.SharedMemory(name=name, create=False)
        except (FileNotFoundError, OSError) as err:
            raise FrameBufferError(f"No shared frame buffer named {name!r}: {err}") from err
        if sys.version_info < (3, 13):
            resource_tracker.unregister(shm._name, "shared_memory")  # type: ignore[attr-defined]
        return cls(shm, owner=False)

    @property
    def name(self) -> str:
        return self._shm.name

    def write(self, frame_id: int, image: np.ndarray, t_mid_ns: int = 0) -> None:
        if image.shape != self.shape:
            raise FrameBufferError(f"Expected a {self.shape} image, got {image.shape}")
        buf = self._shm.buf
        (seq,) = _SEQ.unpack_from(buf, 0)
        _SEQ.pack_into(buf, 0, seq + 1)  # odd: writing
        struct.pack_into("=Qq", buf, 8, frame_id, t_mid_ns)
        self._image[...] = image
        _SEQ.pack_into(buf, 0, seq + 2)

    def read(self) -> tuple[int, int, np.ndarray] | None:
        """(frame id, t_mid_ns, image copy) of the latest frame, or None before the first."""
        buf = self._shm.buf
        while True:
            (s1,) = _SEQ.unpack_from(buf, 0)
            if s1 == 0:
                return None
            if s1 & 1:
                continue
            frame_id, t_mid_ns = struct.unpack_from("=Qq", buf, 8)
            image = self._image.copy()
            (s2,) = _SEQ.unpack_from(buf, 0)
            if s1 == s2:
                return frame_id, t_mid_ns, image

    def wait_for(self, frame_id: int, timeout_s: float) -> tuple[int, np.ndarray]:
        """(t_mid_ns, image) of frame ``frame_id``, polling until ``timeout_s`` passes."""
        deadline = time.monotonic() + timeout_s
        last = None
        while True:
            got = self.read()
            if got is not None and got[0] == frame_id:
                return got[1], got[2]
            last = None if got is None else got[0]
            if time.monotonic() >= deadline:
                raise FrameBufferError(
                    f"Frame {frame_id} did not appear in {self.name!r} within {timeout_s} s; "
                    f"the buffer holds frame {last}"
                )
            time.sleep(0.0002)

    def close(self) -> None:
        self._image = None  # type: ignore[assignment]  # release the exported buffer first
        self._shm.close()
        if self._owner:
            self._shm.unlink()

    def __enter__(self) -> SharedFrameBuffer:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
