"""Keep freed frame-sized buffers in the process's heap instead of returning them to the OS.

Every stage of a tick makes frame-sized numpy temporaries (at 1024²: 4 MB float32, 8 MB
float64 — the render read-back, the smear, the display levels and light, the camera's
electrons, the DPU's background map, ...). glibc serves an allocation above its mmap
threshold (128 KiB at start) with a fresh ``mmap`` and unmaps it on ``free``, so each
temporary is page-faulted (and zeroed) into existence again: on this 2-core VM an 8 MB
``astype(float64)`` took 6.5 ms of CPU that way and 1.2 ms from a warm heap, the simulated
camera's exposure of a 1024² frame 16–19 ms against 12–13 ms (benchmarks/closed_loop.py
notes). :func:`keep_freed_memory` raises the mmap threshold to 64 MiB (a 2048² float64 frame
comes from the heap; glibc's own dynamic threshold stops at 32 MiB and did not settle in
the loop) and the trim threshold so that the freed top of the heap stays mapped for the
next frame.

Nothing numerical changes (the same values land in other addresses); the process keeps
its high-water mark of freed memory mapped (a few hundred MB for a 1024² loop).

Assumptions and limitations: glibc (``mallopt``); elsewhere (musl, macOS) it does nothing
and says so; process-wide, for every thread's arena.
"""

from __future__ import annotations

import ctypes
import ctypes.util
import functools

__all__ = ["MMAP_THRESHOLD_BYTES", "TRIM_THRESHOLD_BYTES", "keep_freed_memory"]

_M_TRIM_THRESHOLD = -1  # glibc malloc.h
_M_MMAP_THRESHOLD = -3
MMAP_THRESHOLD_BYTES = 64 << 20  # a 2048² float64 frame (32 MB) still from the heap
TRIM_THRESHOLD_BYTES = 1 << 30  # free space at the heap's top kept mapped, up to 1 GiB


@functools.cache
def keep_freed_memory() -> bool:
    """Set glibc's mmap and trim thresholds (once per process); True where it took effect."""
    name = ctypes.util.find_library("c")
    if name is None:
        return False
    try:
        mallopt = ctypes.CDLL(name).mallopt
    except (OSError, AttributeError):  # not glibc
        return False
    mallopt.argtypes, mallopt.restype = (ctypes.c_int, ctypes.c_int), ctypes.c_int
    ok = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD_BYTES) == 1
    return mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD_BYTES) == 1 and ok
