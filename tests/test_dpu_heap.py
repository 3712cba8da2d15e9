"""Validates dpu_interfaces.sim.heap: glibc's thresholds set once, frame-sized buffers then
served from the heap, the process still sound.

Reference: glibc's mallopt contract (1 on success) and its allocator's behaviour — a block
at or above the mmap threshold is a mapping of its own (mallinfo2's ``hblks`` counts them),
one below it comes from the heap. No wall-clock assertion: the speed-up is in
benchmarks/closed_loop.py's figures (README prose).
"""

from __future__ import annotations

import ctypes
import ctypes.util
import platform

import numpy as np
import pytest

from dpu_interfaces.sim.heap import TRIM_THRESHOLD_BYTES, keep_freed_memory

glibc = pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only"
)


class _MallInfo2(ctypes.Structure):
    _fields_ = [(name, ctypes.c_size_t) for name in (
        "arena", "ordblks", "smblks", "hblks", "hblkhd", "usmblks", "fsmblks", "uordblks",
        "fordblks", "keepcost")]


def _mmapped_chunks() -> int:
    """glibc's own count of the blocks it serves by mmap (mallinfo2's ``hblks``): counting
    /proc/self/maps lines instead fails where the kernel merges a new mapping with its
    neighbour (seen in the full suite)."""
    libc = ctypes.CDLL(ctypes.util.find_library("c"))
    try:
        mallinfo2 = libc.mallinfo2
    except AttributeError:  # glibc < 2.33
        pytest.skip("glibc without mallinfo2")
    mallinfo2.restype = _MallInfo2
    return int(mallinfo2().hblks)


@glibc
def test_frame_sized_buffers_come_from_the_heap() -> None:
    """Validation Test Description: once set (True, and True again from the cache), an
    8 MB buffer (a 1024² float64 frame) is not an mmapped block of its own while it lives,
    where a buffer no free chunk can hold (the control case) is."""
    assert keep_freed_memory() is True
    assert keep_freed_memory() is True
    warm = np.ones(1 << 20)  # grows the heap once
    del warm
    before = _mmapped_chunks()
    frame = np.ones((1024, 1024))
    assert _mmapped_chunks() == before
    del frame
    # The control: glibc maps a block of its own only when no free chunk holds it, and the
    # heap may keep up to the trim threshold free (after a closed-loop test, it does); 2 GiB
    # is beyond that (np.empty: the pages are never touched).
    big = np.empty(2 * TRIM_THRESHOLD_BYTES // 8)
    assert _mmapped_chunks() == before + 1
    del big
    assert _mmapped_chunks() == before


def test_frame_sized_buffers_round_trip_after_the_call() -> None:
    """Validation Test Description: with the thresholds set, frame-sized arrays allocated,
    freed and allocated again (as a tick does) hold what is written to them: 1024² float64,
    2048² float32 (heap) and 2048 × 4096 float64 (above the threshold: mmap)."""
    keep_freed_memory()
    rng = np.random.default_rng(0)
    for shape, dtype in (
        ((1024, 1024), np.float64),
        ((2048, 2048), np.float32),
        ((2048, 4096), np.float64),
    ):
        for _ in range(3):
            a = rng.random(shape).astype(dtype)
            b = a.copy()
            np.testing.assert_array_equal(a, b)
            del a, b
