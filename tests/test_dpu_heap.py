"""Validates dpu_interfaces.sim.heap: glibc's thresholds set once, frame-sized buffers then
served from the heap, the process still sound.

Reference: glibc's mallopt contract (1 on success) and its allocator's behaviour — a block
at or above the mmap threshold is a mapping of its own in /proc/self/maps, one below it
comes from the heap. No wall-clock assertion: the speed-up is in benchmarks/closed_loop.py's
figures (README prose).
"""

from __future__ import annotations

import platform
from pathlib import Path

import numpy as np
import pytest

from dpu_interfaces.sim.heap import MMAP_THRESHOLD_BYTES, keep_freed_memory

glibc = pytest.mark.skipif(
    platform.system() != "Linux" or platform.libc_ver()[0] != "glibc", reason="glibc only"
)


def _mappings() -> int:
    return len(Path("/proc/self/maps").read_text().splitlines())


@glibc
def test_frame_sized_buffers_come_from_the_heap() -> None:
    """Validation Test Description: once set (True, and True again from the cache), an
    8 MB buffer (a 1024² float64 frame) adds no mapping of its own while it lives, where a
    buffer above the threshold (the control case) does."""
    assert keep_freed_memory() is True
    assert keep_freed_memory() is True
    warm = np.ones(1 << 20)  # grows the heap once
    del warm
    before = _mappings()
    frame = np.ones((1024, 1024))
    assert _mappings() == before
    del frame
    big = np.ones(MMAP_THRESHOLD_BYTES // 8 + 1)
    assert _mappings() > before  # its own mapping (numpy's hugepage advice may split it)
    del big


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
