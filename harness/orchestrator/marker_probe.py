"""One camera's frame-marker probe: display-to-exposure latency from the frame marker.

With ``display.frame_marker`` on, the camera's image chain stamps each displayed frame's id
in a corner (:meth:`FrameMarkerProbe.stamp`, after every other display step) and records the
instant the sink showed it; the camera + DPU hand the pixels of the marker's window out
(``dpu_interfaces.sim.pipeline.MarkerReadout``: in process, or through a small shared-memory
buffer from a sim-DPU process) with the instant of the exposure, and blank them before the
DPU processes the frame. After each exchange :meth:`FrameMarkerProbe.note` reads the marker
back (harness.display.frame_marker) and writes one row of ``marker.csv``:

- ``marker_frame_id``: the displayed frame the exposure saw (−1: no marker read, or no new
  exposure since the last tick), which in triggered modes must be the frame triggered
  (``frame_id``), and in free-running mode says which of the shown frames the DPU's own
  clock caught;
- ``render_to_shown_ms``: render start to the sink's ``show`` returning (render, smear,
  display mapping, marker, sink);
- ``display_to_exposure_ms``: from the instant the sink showed the frame the marker names to
  the exposure that saw it;
- ``shown_to_telemetry_ms``: from the sink's ``show`` to the DPU's telemetry in the harness.

All instants are ``time.monotonic_ns`` of this machine (one clock for the harness and the
sim-DPU process). On a bench the exposure instant is the telemetry's exposure mid-time
mapped through the DPU's ``TimeSync``, and the displayed instant the window's buffer swap.

Assumptions and limitations: the simulated exposure is instantaneous (it reads the frame
buffer when triggered); in free-running mode only the DPU's latest exposure is read, once
per tick; 512 shown instants are kept (older frames read back give no latency); the
readout window is where the patch is drawn on the display: an injected collimator offset or
distortion (``display.collimator``) that moves the patch by more than half a cell in the
camera's image leaves it unread (−1, never a wrong id; 1.5 px reads, 10 px does not) — the
window would have to be placed through the geometric calibration.
"""

from __future__ import annotations

import math
import time
from collections import OrderedDict
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dpu_interfaces.sim.camera import CameraModel
from dpu_interfaces.sim.framebuffer import SharedFrameBuffer
from harness.display.calibration import DisplayCalibration
from harness.display.frame_marker import MarkerLayout, read_marker, stamp, unwrap_frame_id
from harness.orchestrator.telemetry import RowWriter

__all__ = ["FrameMarkerProbe"]

_KEEP_SHOWN = 512  # shown instants kept (frames)
_BRIGHT_FULL_SCALE = 0.25  # the bright cells' level in the camera, of its ADC's range
_NS_PER_MS = 1e6


class FrameMarkerProbe:
    """Stamps one camera's displayed frames and reads the marker back from its camera."""

    def __init__(
        self, height_px: int, width_px: int, max_drive: int, table: Path, linked: bool
    ) -> None:
        self.layout = MarkerLayout.for_image(height_px, width_px)
        self.max_drive = max_drive
        # The window handed out and ignored by the DPU: the patch plus half a cell on its
        # inner sides, room for the reader's search (harness.display.frame_marker).
        grow = self.layout.cell_px // 2
        x0, y0, side, _ = self.layout.window
        wx0, wy0 = max(x0 - grow, 0), max(y0 - grow, 0)
        self.window = (
            wx0,
            wy0,
            min(x0 + side + grow, width_px) - wx0,
            min(y0 + side + grow, height_px) - wy0,
        )
        _, _, ww, wh = self.window
        # the patch sits flush in the window's corner as in the frame's
        self._in_window = MarkerLayout(wh, ww, self.layout.cell_px, self.layout.corner)
        self._buffer = SharedFrameBuffer.create(None, (wh, ww), "uint16") if linked else None
        self._shown_ns: OrderedDict[int, int] = OrderedDict()
        self._table = table
        self._writer: RowWriter | None = None
        self._last_exposure_ns = -1
        self.read = 0
        self.missed = 0

    def pipeline_marker(self) -> dict[str, Any]:
        """The ``marker`` entry of the camera + DPU's configuration (PipelineConfig)."""
        out: dict[str, Any] = {"window": list(self.window)}
        if self._buffer is not None:
            out["readout"] = self._buffer.name
        return out

    def bright_drive(
        self,
        calibration: DisplayCalibration,
        display_gain: float,
        exposure_s: float,
        camera: CameraModel,
    ) -> int:
        """The drive level of the bright cells: the camera sees them at a quarter of its
        ADC's range in this frame's exposure (the DPU's shutter holds the scene's peak at
        half of it), so that they neither sink into the noise nor saturate — a saturated
        cell's blur would spill into its neighbours. The camera sees the panel's light
        divided by the display gain."""
        dn = _BRIGHT_FULL_SCALE * camera.adc_max_dn
        seen = dn * camera.gain_e_per_dn / (camera.electrons_per_radiance_s * exposure_s)
        drive = float(calibration.drive_for(np.array([seen * display_gain]))[0])
        return int(np.clip(np.rint(drive), 1, self.max_drive))

    def stamp(
        self, drive: NDArray[np.integer], frame_id: int, bright_level: int
    ) -> NDArray[np.integer]:
        """The drive frame with ``frame_id``'s marker (the last display step)."""
        return stamp(drive, frame_id, self.layout, bright_level)

    def shown(self, frame_id: int, t_ns: int) -> None:
        """Frame ``frame_id`` is on the display since ``t_ns`` [ns, monotonic]."""
        self._shown_ns[frame_id] = t_ns
        while len(self._shown_ns) > _KEEP_SHOWN:
            self._shown_ns.popitem(last=False)

    def _readout(self, session: object) -> tuple[int, int, NDArray[np.integer]] | None:
        if self._buffer is not None:
            return self._buffer.read()
        marker = getattr(getattr(session, "pipeline", None), "marker", None)
        return None if marker is None else marker.last

    def note(self, tick: int, frame_id: int, render_to_shown_ms: float, session: object) -> None:
        """After frame ``frame_id``'s exchange: read the marker the camera saw, write a row."""
        t_tm = time.monotonic_ns()
        got = self._readout(session)
        seen, lat_ms, sigma = -1, math.nan, math.nan
        if got is not None and got[1] == self._last_exposure_ns:
            got = None  # free-running: no new exposure since the last tick
        if got is not None:
            self._last_exposure_ns = got[1]
            reading = read_marker(got[2], self._in_window)
            if reading is not None:
                seen = unwrap_frame_id(reading.frame_id16, frame_id)
                sigma = reading.contrast_sigma
                t_shown = self._shown_ns.get(seen)
                if t_shown is not None:
                    lat_ms = (got[1] - t_shown) / _NS_PER_MS
        self.read += seen >= 0
        self.missed += seen < 0
        t_shown_own = self._shown_ns.get(frame_id)
        row = {
            "tick": tick,
            "frame_id": frame_id,
            "marker_frame_id": seen,
            "render_to_shown_ms": render_to_shown_ms,
            "display_to_exposure_ms": lat_ms,
            "shown_to_telemetry_ms": (
                math.nan if t_shown_own is None else (t_tm - t_shown_own) / _NS_PER_MS
            ),
            "marker_contrast_sigma": sigma,
        }
        if self._writer is None:
            self._writer = RowWriter(self._table)
        self._writer.write(row)

    def close(self) -> None:
        """Close marker.csv and free the shared readout buffer (idempotent)."""
        for part in (self._writer, self._buffer):
            if part is not None:
                part.close()
        self._writer = self._buffer = None
