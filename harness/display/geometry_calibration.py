"""The geometric calibration file, and the pre-warp the loop applies with it.

A calibration (written by ``comet-hil calibrate-display``, :mod:`harness.display.
calibrate_geometry`) is the fitted collimator model of :mod:`harness.display.geometry` —
camera field direction → display pixel — plus the spots it was fitted to and their
residuals. The loop pre-warps every rendered frame with it: display pixel (u, v) shows the
rendered (ideal pinhole camera) pixel K_C · field_directions(u, v), so that after the real
collimator a star lands at its true field angle.

File format (JSON)::

    {"format": "comet-hil display geometry", "version": 1,
     "display": {"width_px": W, "height_px": H},
     "camera": {"K": [[...]], "distortion": [k1, k2, p1, p2, k3]},   # the camera used
     "model": {"focal_px": f, "principal_point_px": [c_u, c_v],
               "rotation_vector_rad": [rx, ry, rz],
               "distortion": {"k1":…, "k2":…, "p1":…, "p2":…, "k3":…},
               "sigma": {"focal_px":…, …}},                       # 1σ from the fit
     "convention": "…",                                             # the equations, in words
     "spots": [{"u_px", "v_px", "x_C", "y_C", "residual_x_arcsec", "residual_y_arcsec"}, …],
     "residual_arcsec_rms": r, "residual_arcsec_max": m}

``x_C, y_C`` are the measured camera normalised coordinates (tan of the field angles);
residuals are predicted minus measured field angle; the RMS is √mean(Δx² + Δy²).

Assumptions and limitations: the rendered frame has the camera's grid and the display the
panel's; the camera's own intrinsics are known (its calibration is not this one's job).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.display.geometry import CollimatorGeometry, prewarp_maps, remap_radiance
from harness.display.model import DisplayError

__all__ = ["GeometryCalibration", "Prewarp", "load_geometry", "save_geometry"]

_FORMAT = "comet-hil display geometry"
_CONVENTION = (
    "camera normalised coordinates (x/z, y/z; +x right, +y down, +z boresight) are rotated "
    "by the rotation vector into the collimator frame, distorted with OpenCV's Brown-Conrady "
    "model (k1, k2, p1, p2, k3) and scaled: u = focal_px * x_d + c_u, v = focal_px * y_d + "
    "c_v (display pixels, centres at integers) - cv2.projectPoints with K = [[f, 0, c_u], "
    "[0, f, c_v], [0, 0, 1]], tvec = 0"
)
_DIST_NAMES = ("k1", "k2", "p1", "p2", "k3")
_ARCSEC_PER_RAD = 180 * 3600 / np.pi


@dataclass(frozen=True, slots=True)
class GeometryCalibration:
    """A fitted display geometry and the spots it came from."""

    geometry: CollimatorGeometry
    display_size_px: tuple[int, int]  # (width, height)
    spots_uv_px: NDArray[np.float64]  # (N, 2) display pixels shown
    measured_xy_C: NDArray[np.float64]  # (N, 2) camera normalised coordinates measured
    camera_K: NDArray[np.float64]
    camera_distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0)
    sigma: dict[str, float] | None = None  # 1σ of the fitted parameters

    @property
    def residuals_arcsec(self) -> NDArray[np.float64]:
        """(N, 2) predicted − measured field angle of each spot [″]."""
        from harness.display.geometry import field_directions

        x, y = field_directions(self.geometry, self.spots_uv_px[:, 0], self.spots_uv_px[:, 1])
        m = self.measured_xy_C
        return _ARCSEC_PER_RAD * np.stack(
            [np.arctan(x) - np.arctan(m[:, 0]), np.arctan(y) - np.arctan(m[:, 1])], axis=1
        )

    @property
    def residual_arcsec_rms(self) -> float:
        r = self.residuals_arcsec
        return float(np.sqrt(np.mean(np.sum(r * r, axis=1)))) if r.size else float("nan")


def save_geometry(cal: GeometryCalibration, path: str | Path) -> None:
    g, res = cal.geometry, cal.residuals_arcsec
    doc: dict[str, Any] = {
        "format": _FORMAT,
        "version": 1,
        "display": {"width_px": cal.display_size_px[0], "height_px": cal.display_size_px[1]},
        "camera": {
            "K": np.asarray(cal.camera_K).tolist(),
            "distortion": [float(k) for k in cal.camera_distortion],
        },
        "model": {
            "focal_px": g.focal_px,
            "principal_point_px": [g.cu_px, g.cv_px],
            "rotation_vector_rad": list(g.rotvec_rad),
            "distortion": dict(zip(_DIST_NAMES, g.distortion, strict=True)),
            "sigma": cal.sigma or {},
        },
        "convention": _CONVENTION,
        "spots": [
            {
                "u_px": float(uv[0]),
                "v_px": float(uv[1]),
                "x_C": float(xy[0]),
                "y_C": float(xy[1]),
                "residual_x_arcsec": float(r[0]),
                "residual_y_arcsec": float(r[1]),
            }
            for uv, xy, r in zip(cal.spots_uv_px, cal.measured_xy_C, res, strict=True)
        ],
        "residual_arcsec_rms": cal.residual_arcsec_rms,
        "residual_arcsec_max": float(np.max(np.hypot(res[:, 0], res[:, 1]))),
    }
    Path(path).write_text(json.dumps(doc, indent=1))


def load_geometry(path: str | Path) -> GeometryCalibration:
    """Read and check a calibration file (format, version, keys, a valid model)."""
    try:
        doc = json.loads(Path(path).read_text())
    except (OSError, ValueError) as err:
        raise DisplayError(f"{path}: not a readable JSON display geometry file: {err}") from err
    if not isinstance(doc, dict) or doc.get("format") != _FORMAT or doc.get("version") != 1:
        got = (doc.get("format"), doc.get("version")) if isinstance(doc, dict) else doc
        raise DisplayError(f"{path}: expected format {_FORMAT!r} version 1; got {got!r}")
    try:
        m = doc["model"]
        geometry = CollimatorGeometry(
            focal_px=float(m["focal_px"]),
            cu_px=float(m["principal_point_px"][0]),
            cv_px=float(m["principal_point_px"][1]),
            rotvec_rad=tuple(float(a) for a in m["rotation_vector_rad"]),  # type: ignore[arg-type]
            distortion=tuple(float(m["distortion"][k]) for k in _DIST_NAMES),  # type: ignore[arg-type]
        )
        spots = doc["spots"]
        return GeometryCalibration(
            geometry=geometry,
            display_size_px=(int(doc["display"]["width_px"]), int(doc["display"]["height_px"])),
            spots_uv_px=np.array([[s["u_px"], s["v_px"]] for s in spots], dtype=np.float64),
            measured_xy_C=np.array([[s["x_C"], s["y_C"]] for s in spots], dtype=np.float64),
            camera_K=np.asarray(doc["camera"]["K"], dtype=np.float64),
            camera_distortion=tuple(float(k) for k in doc["camera"]["distortion"]),
            sigma={str(k): float(v) for k, v in m.get("sigma", {}).items()},
        )
    except KeyError as err:
        raise DisplayError(f"{path}: missing key {err.args[0]!r}") from err
    except (TypeError, ValueError, IndexError) as err:
        raise DisplayError(f"{path}: a malformed display geometry: {err}") from err


class Prewarp:
    """The pre-warp of every rendered frame (camera grid) onto the display (panel grid)."""

    def __init__(
        self,
        cal: GeometryCalibration,
        camera_K: NDArray[np.float64],
        display_size_px: tuple[int, int],
    ) -> None:
        if tuple(display_size_px) != tuple(cal.display_size_px):
            raise DisplayError(
                f"the display geometry was calibrated on a {cal.display_size_px[0]}×"
                f"{cal.display_size_px[1]} display; this display is {display_size_px[0]}×"
                f"{display_size_px[1]}"
            )
        self.calibration = cal
        self.maps = prewarp_maps(cal.geometry, np.asarray(camera_K), *display_size_px)

    def warp(self, rendered: NDArray[np.floating]) -> NDArray[np.float32]:
        """The display frame that shows ``rendered`` at its true field angles."""
        return remap_radiance(rendered, self.maps)
