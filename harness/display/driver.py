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

Assumptions and limitations: the target is clipped to the calibrated range (radiance below
black or above full drive is lost, counted in ``clipped_fraction``); dither costs noise of
1/√12 drive step rms per pixel; float32 dither has a resolution of 2⁻²⁴ drive step.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from harness.display.calibration import DisplayCalibration
from harness.display.model import DisplayError, DisplayModel

__all__ = ["DisplayDriver"]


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

    def drive_levels(self, radiance: NDArray[np.floating]) -> NDArray[np.uint16]:
        """Integer drive levels for a radiance frame [W m⁻² sr⁻¹ nm⁻¹] of the display's size."""
        m = self.model
        arr = np.asarray(radiance)
        if arr.shape != (m.height_px, m.width_px) or arr.dtype.kind != "f":
            raise DisplayError(
                f"the display expected a float radiance frame of shape ({m.height_px}, "
                f"{m.width_px}); got shape {arr.shape}, dtype {arr.dtype}"
            )
        target = np.multiply(arr, self.scene_gain, dtype=np.float64)
        lo, hi = self.calibration.radiance[0], self.calibration.radiance[-1]
        clipped = np.count_nonzero(target < lo) + np.count_nonzero(target > hi)
        self.clipped_fraction = clipped / target.size
        drive = self.calibration.drive_for(target)
        if m.dither == "temporal":
            drive += self._rng.random(drive.shape, dtype=np.float32)
            return drive.astype(np.uint16)  # truncation = floor: drive + u ≥ 0
        if self._spatial is not None:
            drive += self._spatial
        return np.clip(np.rint(drive, out=drive), 0, m.max_drive, out=drive).astype(np.uint16)
