"""The virtual display: shows drive levels to the simulated camera instead of a panel.

The emitted radiance (:meth:`DisplayModel.emitted_radiance`) is resampled from the display's
pixel grid to the camera's ideal (pinhole) grid through the collimator geometry: camera pixel
(x, y) looks at field angle (x − c_x)·ifov_cam, which is display pixel c_u + that angle /
ifov_disp (small-angle, both grids centred on the optical axis). Equal grids are passed
through untouched, which keeps the quantised frame bit-exact for the camera.

The emitted radiance of each drive level is tabulated once (2^bits entries, the model's own
:meth:`~DisplayModel.emitted_radiance`), and a frame is a table look-up (``np.take``) — the
same numbers, without a power law per pixel.

A display model with an injected collimator distortion or misalignment
(:mod:`harness.display.geometry`) is resampled through that map instead (``cv2.remap``).

Assumptions and limitations: without an injected geometry, display and camera axes are
aligned (no roll or decentre of the stimulator); bilinear resampling (``cv2.warpAffine``)
when the grids differ, which smooths the quantisation steps a little.
"""

from __future__ import annotations

import cv2
import numpy as np
from numpy.typing import NDArray

from harness.display.geometry import camera_to_display_maps, remap_radiance
from harness.display.model import DisplayModel
from renderer.scene import CameraIntrinsics

__all__ = ["VirtualDisplaySink"]


class VirtualDisplaySink:
    def __init__(self, model: DisplayModel, camera: CameraIntrinsics) -> None:
        self.model = model
        self.camera = camera
        self.last_drive: NDArray[np.uint16] | None = None
        self._emitted_lut = model.emitted_radiance(np.arange(model.max_drive + 1))
        # an injected collimator distortion / misalignment (harness.display.geometry)
        self._optics = None if model.ideal_geometry else camera_to_display_maps(
            model.geometry, camera.K, camera.width_px, camera.height_px
        )

    def show(self, drive: NDArray[np.integer]) -> NDArray[np.float64]:
        """Show a drive frame; returns the radiance on the camera's ideal pixel grid."""
        d = self.last_drive = np.asarray(drive)
        if d.dtype.kind in "ui" and d.size and 0 <= d.min() and d.max() <= self.model.max_drive:
            emitted = np.take(self._emitted_lut, d)
        else:
            emitted = self.model.emitted_radiance(d)  # validates; raises on a bad frame
        if self._optics is not None:
            return remap_radiance(emitted, self._optics, self.model.black_radiance).astype(
                np.float64
            )
        m, cam = self.model, self.camera
        same_grid = (m.width_px, m.height_px) == (cam.width_px, cam.height_px)
        if same_grid and abs(m.ifov_rad / cam.ifov_rad - 1) < 1e-6:
            return emitted
        s = cam.ifov_rad / m.ifov_rad  # display pixels per camera pixel
        cx, cy = cam.principal_point_px
        cu, cv = (m.width_px - 1) / 2, (m.height_px - 1) / 2
        M = np.array([[s, 0.0, cu - s * cx], [0.0, s, cv - s * cy]])  # camera px → display px
        return cv2.warpAffine(
            emitted,
            M,
            (cam.width_px, cam.height_px),
            flags=cv2.INTER_LINEAR | cv2.WARP_INVERSE_MAP,
            borderMode=cv2.BORDER_CONSTANT,
            borderValue=float(m.black_radiance),
        )
