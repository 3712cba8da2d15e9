"""The HDMI sink under Xvfb: what is shown must be exactly the drive levels given."""

import os
import subprocess
import time
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from harness.display.model import DisplayError, DisplayModel
from harness.display.window_sink import WindowSink

W, H = 160, 120


@pytest.fixture(scope="module")
def xvfb() -> Iterator[str]:
    """A private Xvfb server (one 160×120×24 screen); DISPLAY points at it for the module."""
    number = 90 + os.getpid() % 500
    proc = subprocess.Popen(
        ["Xvfb", f":{number}", "-screen", "0", f"{W}x{H}x24", "-nolisten", "tcp"],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    sock = Path(f"/tmp/.X11-unix/X{number}")
    for _ in range(100):
        if sock.exists():
            break
        time.sleep(0.05)
    old = os.environ.get("DISPLAY")
    os.environ["DISPLAY"] = f":{number}"
    yield f":{number}"
    if old is None:
        del os.environ["DISPLAY"]
    else:
        os.environ["DISPLAY"] = old
    proc.terminate()
    proc.wait(timeout=10)


@pytest.mark.gl
def test_window_shows_exact_drive_levels_against_readback(xvfb: str) -> None:
    """Validation Test Description: a full-screen window on Xvfb's monitor 0 shown a random
    8-bit drive frame (every level 0..255 present) and then a gradient must read back from
    the front buffer equal to the drive levels, pixel for pixel (zero tolerance)."""
    model = DisplayModel(width_px=W, height_px=H, bit_depth=8)
    rng = np.random.default_rng(1)
    frames = [
        rng.integers(0, 256, size=(H, W), dtype=np.uint16),
        np.tile(np.arange(W, dtype=np.uint16) * 255 // (W - 1), (H, 1)),
    ]
    frames[0].ravel()[:256] = np.arange(256)
    with WindowSink(model, monitor_index=0) as sink:
        for drive in frames:
            sink.show(drive)
            np.testing.assert_array_equal(sink.read_back(), drive)


@pytest.mark.gl
def test_window_refuses_mismatched_monitor(xvfb: str) -> None:
    """Validation Test Description: a display model larger than the monitor, a 10-bit model
    on an 8-bit visual, or a monitor index that does not exist must raise DisplayError
    naming the mismatch, and a frame of the wrong shape must be refused by show()."""
    with pytest.raises(DisplayError, match=f"runs at {W} x {H}; the display model is 640 x 480"):
        WindowSink(DisplayModel(width_px=640, height_px=480))
    with pytest.raises(DisplayError, match="8 bits per channel; the display model needs 10"):
        WindowSink(DisplayModel(width_px=W, height_px=H, bit_depth=10))
    with pytest.raises(DisplayError, match="monitor 3 requested; 1 connected"):
        WindowSink(DisplayModel(width_px=W, height_px=H), monitor_index=3)
    with WindowSink(DisplayModel(width_px=W, height_px=H)) as sink:
        with pytest.raises(DisplayError, match="got shape"):
            sink.show(np.zeros((H, W + 1), dtype=np.uint16))
