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

On the GPU (``drive_levels(..., gpu=DisplayPass)``, :mod:`renderer.gl.display_pass`) the
same mapping runs as a GL pass on a float32 frame, with this driver's dither stream: the
levels are bit-identical to the CPU path's (the pass flags the fragments whose float32 level
is within its error bound of a rounding boundary, a few in a thousand, and those are redone
here by the CPU code), and the clipped count is taken on the host frame against float32
thresholds that decide exactly as the float64 test.

Assumptions and limitations: the target is clipped to the calibrated range (radiance below
black or above full drive is lost, counted in ``clipped_fraction``); dither costs noise of
1/√12 drive step rms per pixel; float32 dither has a resolution of 2⁻²⁴ drive step.
"""

from __future__ import annotations

import threading
from concurrent.futures import Future, ThreadPoolExecutor
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from harness.display.calibration import DisplayCalibration
from harness.display.model import DisplayError, DisplayModel

if TYPE_CHECKING:  # typing only: the CPU path needs no GL
    from renderer.gl.display_pass import DisplayPass

__all__ = ["DisplayDriver", "clip_thresholds"]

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
        self._gpu_table: object | None = None  # the calibration's DriveTable, built on first use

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

    def drive_levels(
        self, radiance: NDArray[np.floating], gpu: DisplayPass | None = None
    ) -> NDArray[np.uint16]:
        """Integer drive levels for a radiance frame [W m⁻² sr⁻¹ nm⁻¹] of the display's size.

        ``gpu``: map on the GPU with that pass (its context current); the frame must then be
        float32 (what the renderer gives), and the levels are those of the CPU path.
        """
        m = self.model
        arr = np.asarray(radiance)
        if arr.shape != (m.height_px, m.width_px) or arr.dtype.kind != "f":
            raise DisplayError(
                f"the display expected a float radiance frame of shape ({m.height_px}, "
                f"{m.width_px}); got shape {arr.shape}, dtype {arr.dtype}"
            )
        u = self._dither(arr.shape) if m.dither == "temporal" else self._spatial
        if gpu is not None:
            return self._drive_levels_gpu(arr, u, gpu)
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

    def _drive_levels_gpu(
        self, arr: NDArray[np.floating], u: NDArray[np.floating] | None, gpu: DisplayPass
    ) -> NDArray[np.uint16]:
        from renderer.gl.display_pass import NEAR_BIT, DriveTable

        if arr.dtype != np.float32:
            raise DisplayError(f"the GPU display path takes a float32 frame; got {arr.dtype}")
        m, cal = self.model, self.calibration
        table = self._gpu_table
        if not isinstance(table, DriveTable):
            table = self._gpu_table = DriveTable.of(
                np.asarray(cal.radiance), np.asarray(cal.drive_levels)
            )
        gpu.set_table(table)
        fbo = gpu.render(gpu.upload(arr), self.scene_gain, m.max_drive, m.dither, u)
        # with a GPU pre-warp the mapped frame is the warped one: read it back once (the
        # clipped count and the flagged levels need it)
        if gpu.prewarp is not None:
            arr = gpu.read_source()
        # the clipped count on the host while the GL queue runs
        t_lo, t_hi = clip_thresholds(self.scene_gain, cal.radiance[0], cal.radiance[-1])
        clipped = np.count_nonzero(arr < t_lo) + np.count_nonzero(arr > t_hi)
        self.clipped_fraction = clipped / arr.size
        if m.dither == "temporal":
            self._next_u = _pool().submit(self._rng.random, arr.shape, dtype=np.float32)
        out = gpu.read(fbo)
        # The few levels the pass flagged (float32 within its error bound of a rounding
        # boundary): redone here by the CPU path itself, so every level is the CPU's.
        flat = out.reshape(-1)
        near = np.flatnonzero(flat >= NEAR_BIT)  # levels have <= 12 bits; 10x `& NEAR_BIT`
        if near.size:
            sub = np.empty(near.size, np.uint16)
            self._levels(arr.reshape(-1)[near], None if u is None else u.reshape(-1)[near], sub)
            flat[near] = sub
        return out


def clip_thresholds(gain: float, lo: float, hi: float) -> tuple[np.float32, np.float32]:
    """float32 (t_lo, t_hi) with ``a < t_lo`` ⇔ float64(a)·gain < lo and ``a > t_hi`` ⇔
    float64(a)·gain > hi for every float32 a (gain > 0: the product is monotonic in a)."""
    g = float(gain)
    if not (g > 0.0 and np.isfinite(g)):
        raise DisplayError(f"the display gain must be finite and > 0; got {gain}")
    inf = np.float32(np.inf)
    t_lo = np.float32(lo / g)
    while t_lo > -inf and float(t_lo) * g >= lo:
        t_lo = np.nextafter(t_lo, -inf)
    while float(t_lo) * g < lo:
        t_lo = np.nextafter(t_lo, inf)  # now the smallest a with a·gain >= lo
    t_hi = np.float32(hi / g)
    while t_hi < inf and float(t_hi) * g <= hi:
        t_hi = np.nextafter(t_hi, inf)
    while float(t_hi) * g > hi:
        t_hi = np.nextafter(t_hi, -inf)  # now the largest a with a·gain <= hi
    return t_lo, t_hi
