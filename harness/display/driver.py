"""Radiance → display drive levels: the calibration's inverse, quantisation and dithering.

The target radiance (scene radiance × ``scene_gain``, the stimulator's brightness scale)
becomes a fractional drive level through the calibration, then an integer of the panel's
bit depth. Without dithering, rounding bands faint, smooth coma into a few flat terraces and
biases its centre of brightness. With dithering, uniform noise of ±½ drive step is added
before rounding (non-subtractive dither, Schuchman 1964), which makes the expected emitted
radiance equal to the calibration's piecewise-linear curve at the fractional level — so the
*mean* picture is unbiased. ``temporal`` draws new noise every frame (the camera's exposure
or the DPU's frame averaging integrates it); ``spatial`` uses one fixed seeded pattern (the
CoB's sum over many pixels averages it within a single frame).

Temporal dither is drawn as float32 uniforms u ∈ [0, 1) and the level is ⌊d + u⌋, which has
the distribution of rint(d + u − ½) (they differ only on ties, of probability zero) and needs
no clip: d lies in the calibrated range, so ⌊d + u⌋ does too — one pass instead of four.
The next frame's dither is drawn on a background thread once a frame is done (the same
draws in the same order as in line), and the frame is mapped as two halves of rows, one on
that thread (numpy's ``interp`` and ufuncs release the GIL): the per-pixel arithmetic is
the same, so the levels are bit-identical to a single pass.

Assumptions and limitations: the target is clipped to the calibrated range (radiance below
black or above full drive is lost, counted in ``clipped_fraction``); dither costs noise of
1/√12 drive step rms per pixel; float32 dither has a resolution of 2⁻²⁴ drive step.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, ThreadPoolExecutor

import numpy as np
from numpy.typing import NDArray

from harness.display.calibration import DisplayCalibration
from harness.display.model import DisplayError, DisplayModel

__all__ = ["DisplayDriver"]

_POOL: ThreadPoolExecutor | None = None  # one helper thread for every driver
_POOL_LOCK = threading.Lock()


def _pool() -> ThreadPoolExecutor:
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(1, thread_name_prefix="display-driver")
        return _POOL


class DisplayDriver:
    """Stateful (frame counter, seeded dither) mapper of radiance frames to drive levels."""

    def __init__(
        self,
        model: DisplayModel,
        calibration: DisplayCalibration,
        seed: int | np.random.Generator = 0,
        scene_gain: float = 1.0,
    ) -> None:
        if calibration.bit_depth != model.bit_depth:
            raise DisplayError(
                f"the calibration is for a {calibration.bit_depth}-bit display, the model is "
                f"{model.bit_depth}-bit"
            )
        self.model = model
        self.calibration = calibration
        self.scene_gain = float(scene_gain)
        self._rng = seed if isinstance(seed, np.random.Generator) else np.random.default_rng(seed)
        shape = (model.height_px, model.width_px)
        self._spatial = (
            self._rng.uniform(-0.5, 0.5, size=shape) if model.dither == "spatial" else None
        )
        self.clipped_fraction = 0.0
        # The next frame's dither: a Future while being drawn, an array once unpickled.
        self._next_u: Future[NDArray[np.float32]] | NDArray[np.float32] | None = None

    def __getstate__(self) -> dict[str, object]:
        state = dict(self.__dict__)
        if isinstance(self._next_u, Future):
            state["_next_u"] = self._next_u.result()  # the draw is made: keep the stream
        return state

    def _dither(self, shape: tuple[int, ...]) -> NDArray[np.float32]:
        pending, self._next_u = self._next_u, None
        if pending is not None:
            u = pending.result() if isinstance(pending, Future) else pending
            if u.shape == shape:
                return u
        return self._rng.random(shape, dtype=np.float32)

    def _levels(
        self, arr: NDArray[np.floating], u: NDArray[np.floating] | None, out: NDArray[np.uint16]
    ) -> int:
        """Drive levels of a block of rows into ``out``; returns its clipped pixel count."""
        target = np.multiply(arr, self.scene_gain, dtype=np.float64)
        lo, hi = self.calibration.radiance[0], self.calibration.radiance[-1]
        clipped = np.count_nonzero(target < lo) + np.count_nonzero(target > hi)
        drive = self.calibration.drive_for(target)
        if self.model.dither == "temporal":
            drive += u
            out[...] = drive  # unsafe cast = truncation = floor: drive + u ≥ 0
            return clipped
        if u is not None:
            drive += u
        out[...] = np.clip(np.rint(drive, out=drive), 0, self.model.max_drive, out=drive)
        return clipped

    def drive_levels(self, radiance: NDArray[np.floating]) -> NDArray[np.uint16]:
        """Integer drive levels for a radiance frame [W m⁻² sr⁻¹ nm⁻¹] of the display's size."""
        m = self.model
        arr = np.asarray(radiance)
        if arr.shape != (m.height_px, m.width_px) or arr.dtype.kind != "f":
            raise DisplayError(
                f"the display expected a float radiance frame of shape ({m.height_px}, "
                f"{m.width_px}); got shape {arr.shape}, dtype {arr.dtype}"
            )
        u = self._dither(arr.shape) if m.dither == "temporal" else self._spatial
        out = np.empty(arr.shape, dtype=np.uint16)
        h = arr.shape[0] // 2
        low = slice(h, None)
        other = _pool().submit(self._levels, arr[low], None if u is None else u[low], out[low])
        clipped = self._levels(arr[:h], None if u is None else u[:h], out[:h])
        clipped += other.result()
        self.clipped_fraction = clipped / arr.size
        if m.dither == "temporal":
            self._next_u = _pool().submit(self._rng.random, arr.shape, dtype=np.float32)
        return out
