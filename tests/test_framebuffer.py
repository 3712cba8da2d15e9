"""Tests of dpu_interfaces.sim.framebuffer: the shared-memory frame buffer."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest

from dpu_interfaces.sim.framebuffer import FrameBufferError, SharedFrameBuffer


def test_frame_written_is_read_back_exactly_in_another_process() -> None:
    """Validation Test Description: a 64×64 uint16 frame with id 7 written by this process is
    read by a separate Python process attaching by name; the child prints the id, t_mid_ns
    and the image checksum, which must equal this side's exactly; the child's exit must not
    unlink the segment (it is still readable here afterwards)."""
    img = np.random.default_rng(0).integers(0, 4096, size=(64, 64), dtype=np.uint16)
    with SharedFrameBuffer.create(None, (64, 64), "uint16") as fb:
        assert fb.read() is None
        fb.write(7, img, t_mid_ns=123)
        code = (
            "import sys; from dpu_interfaces.sim.framebuffer import SharedFrameBuffer as F;"
            f"fb = F.attach({fb.name!r}); i, t, im = fb.read();"
            "print(i, t, int(im.astype('int64').sum())); fb.close()"
        )
        out = subprocess.run([sys.executable, "-W", "error", "-c", code], capture_output=True,
                             text=True, timeout=30, check=True)
        assert out.stdout.split() == ["7", "123", str(int(img.astype(np.int64).sum()))]
        assert out.stderr == ""
        frame_id, t_mid_ns, back = fb.read()
        assert (frame_id, t_mid_ns) == (7, 123)
        np.testing.assert_array_equal(back, img)


def test_wait_for_times_out_naming_the_frame_held() -> None:
    """Validation Test Description: waiting 0.05 s for frame 2 while frame 1 is shown raises
    FrameBufferError naming both ids; a wrong image shape is refused."""
    with SharedFrameBuffer.create(None, (4, 4), "uint8") as fb:
        fb.write(1, np.ones((4, 4), np.uint8))
        with pytest.raises(FrameBufferError, match="Frame 2 did not appear.*holds frame 1"):
            fb.wait_for(2, 0.05)
        with pytest.raises(FrameBufferError, match=r"Expected a \(4, 4\) image"):
            fb.write(3, np.ones((5, 4), np.uint8))
        t_mid_ns, image = fb.wait_for(1, 0.05)
        assert t_mid_ns == 0 and image.sum() == 16
