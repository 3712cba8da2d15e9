"""The stimulator's geometry: camera field direction ↔ display pixel through the collimator.

The collimator images the panel at infinity, so it is a camera looking out of the bench:
a display pixel is where the collimator "projects" a field direction. The model is OpenCV's
camera model with the collimator's own frame D:

    d_D = R · d_C                      (misalignment: a small rotation, camera frame C → D)
    (x, y) = (d_D,x / d_D,z, d_D,y / d_D,z)
    r² = x² + y²,  radial = 1 + k1 r² + k2 r⁴ + k3 r⁶
    x_d = x·radial + 2 p1 x y + p2 (r² + 2 x²)            (Brown–Conrady, Brown 1966;
    y_d = y·radial + p1 (r² + 2 y²) + 2 p2 x y              OpenCV's ``projectPoints``)
    (u, v) = (f·x_d + c_u, f·y_d + c_v)                   [display px]

with ``f`` = scale · collimator focal / pixel pitch (a focal or pitch error is ``scale``)
and (c_u, c_v) the display pixel on the collimator axis (a panel decentre is an offset).
:func:`display_pixels` is that map; :func:`field_directions` its inverse (Newton on the
2×2 distortion Jacobian, as ``cv2.undistortPoints`` inverts it by fixed-point iteration).
Both are pure NumPy; tests/test_display_geometry.py checks them against ``cv2.projectPoints``
and ``cv2.undistortPoints``.

Three resampling maps use it: the SIL collimator (what a camera pixel sees of the panel,
:func:`camera_to_display_maps`), and the pre-warp that the loop applies to every rendered
frame (:func:`prewarp_maps`: which rendered pixel each display pixel must show), both for
``cv2.remap``.

Assumptions and limitations: the collimator is a thin optical system with one centre of
projection (no pupil aberration); a tip/tilt of D with respect to C is, to second order in
the field angle, a shift of (c_u, c_v) — a calibration cannot separate them and fits the
shift (:mod:`harness.display.calibrate_geometry`; what is left after the fit: < 0.01 px
over a 5° field for 100″ of tip and of tilt); bilinear resampling (``cv2.remap``; OpenCV 5
interpolates float32 frames with float weights, tests/test_display_prewarp_gl.py) keeps a
star's intensity-weighted centroid where the map puts it, to first order in the map's
variation across the star, and widens it a little.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from harness.display.model import DisplayError

__all__ = [
    "CollimatorGeometry",
    "camera_to_display_maps",
    "display_pixels",
    "field_directions",
    "prewarp_maps",
    "remap_radiance",
]

_NEWTON_STEPS = 20
_NEWTON_TOL = 1e-15  # [-] normalised coordinate, ~2e-11 px at f = 12 000 px
_MAX_DISTORTION = 0.25  # [-] |x_d − x| / |x| refused above this at the field corner


@dataclass(frozen=True, slots=True)
class CollimatorGeometry:
    """Camera field direction → display pixel (module doc); identity = the nominal bench."""

    focal_px: float  # [display px] per unit tan(field angle)
    cu_px: float  # [display px] collimator axis on the panel
    cv_px: float  # [display px]
    rotvec_rad: tuple[float, float, float] = (0.0, 0.0, 0.0)  # [rad] C → D rotation vector
    distortion: tuple[float, float, float, float, float] = (0.0, 0.0, 0.0, 0.0, 0.0)
    # OpenCV's order (k1, k2, p1, p2, k3) [-]

    def __post_init__(self) -> None:
        if not (np.isfinite(self.focal_px) and self.focal_px > 0):
            raise DisplayError(f"a collimator focal length must be > 0 px; got {self.focal_px}")
        if len(self.distortion) != 5 or len(self.rotvec_rad) != 3:
            raise DisplayError(
                "a collimator geometry takes 5 distortion terms (k1, k2, p1, p2, k3) and a "
                f"3-vector rotation; got {len(self.distortion)} and {len(self.rotvec_rad)}"
            )

    @property
    def K(self) -> NDArray[np.float64]:
        """The collimator as an OpenCV camera matrix (display px)."""
        return np.array(
            [[self.focal_px, 0.0, self.cu_px], [0.0, self.focal_px, self.cv_px], [0, 0, 1.0]]
        )

    @property
    def R(self) -> NDArray[np.float64]:
        """C → D rotation matrix."""
        return Rotation.from_rotvec(self.rotvec_rad).as_matrix()

    @property
    def has_distortion(self) -> bool:
        return any(self.distortion)

    def check_monotonic(self, corner_tan: float) -> None:
        """Refuse a distortion that folds the field (or exceeds 25 %) out to ``corner_tan``."""
        r = np.linspace(0.0, corner_tan, 256)
        k1, k2, _, _, k3 = self.distortion
        r_d = r * (1 + k1 * r**2 + k2 * r**4 + k3 * r**6)
        if np.any(np.diff(r_d) <= 0) or abs(r_d[-1] / max(r[-1], 1e-30) - 1) > _MAX_DISTORTION:
            raise DisplayError(
                "the collimator's radial distortion (k1, k2, k3) = "
                f"{(k1, k2, k3)} must be monotonic and below {_MAX_DISTORTION:.0%} out to the "
                f"field corner (tan {corner_tan:.4g}); it reaches {r_d[-1] / r[-1] - 1:+.3%}"
            )


def _distort(
    x: NDArray[np.float64], y: NDArray[np.float64], dist: tuple[float, ...]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    k1, k2, p1, p2, k3 = dist
    r2 = x * x + y * y
    radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
    return (
        x * radial + 2 * p1 * x * y + p2 * (r2 + 2 * x * x),
        y * radial + p1 * (r2 + 2 * y * y) + 2 * p2 * x * y,
    )


def _undistort(
    xd: NDArray[np.float64], yd: NDArray[np.float64], dist: tuple[float, ...]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Newton's method on (x, y) ↦ distort(x, y) − (x_d, y_d), started at (x_d, y_d)."""
    k1, k2, p1, p2, k3 = dist
    x, y = xd.copy(), yd.copy()
    for _ in range(_NEWTON_STEPS):
        fx, fy = _distort(x, y, dist)
        ex, ey = fx - xd, fy - yd
        r2 = x * x + y * y
        radial = 1 + r2 * (k1 + r2 * (k2 + r2 * k3))
        dradial = 2 * (k1 + r2 * (2 * k2 + 3 * r2 * k3))  # d radial / d(r²) · 2
        a = radial + x * x * dradial + 2 * p1 * y + 6 * p2 * x  # ∂x_d/∂x
        b = x * y * dradial + 2 * p1 * x + 2 * p2 * y  # ∂x_d/∂y = ∂y_d/∂x
        d = radial + y * y * dradial + 6 * p1 * y + 2 * p2 * x  # ∂y_d/∂y
        det = a * d - b * b
        dx, dy = (d * ex - b * ey) / det, (a * ey - b * ex) / det
        x -= dx
        y -= dy
        if (
            float(np.max(np.abs(dx), initial=0.0)) < _NEWTON_TOL
            and float(np.max(np.abs(dy), initial=0.0)) < _NEWTON_TOL
        ):
            break
    return x, y


def display_pixels(
    g: CollimatorGeometry, x_C: NDArray[np.float64], y_C: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """[display px] where the direction of camera normalised coordinates (x/z, y/z) shows."""
    x_C, y_C = np.asarray(x_C, dtype=np.float64), np.asarray(y_C, dtype=np.float64)
    if any(g.rotvec_rad):
        d = np.stack([x_C, y_C, np.ones_like(x_C)], axis=-1) @ g.R.T
        x, y = d[..., 0] / d[..., 2], d[..., 1] / d[..., 2]
    else:
        x, y = x_C, y_C
    xd, yd = _distort(x, y, g.distortion) if g.has_distortion else (x, y)
    return g.focal_px * xd + g.cu_px, g.focal_px * yd + g.cv_px


def field_directions(
    g: CollimatorGeometry, u_px: NDArray[np.float64], v_px: NDArray[np.float64]
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Camera normalised coordinates (x/z, y/z) of the field direction display pixel
    (u, v) is seen at: the inverse of :func:`display_pixels`."""
    xd = (np.asarray(u_px, dtype=np.float64) - g.cu_px) / g.focal_px
    yd = (np.asarray(v_px, dtype=np.float64) - g.cv_px) / g.focal_px
    x, y = _undistort(xd, yd, g.distortion) if g.has_distortion else (xd, yd)
    if not any(g.rotvec_rad):
        return x, y
    d = np.stack([x, y, np.ones_like(x)], axis=-1) @ g.R  # R⁻¹ = Rᵀ
    return d[..., 0] / d[..., 2], d[..., 1] / d[..., 2]


def _grid(width: int, height: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return np.meshgrid(np.arange(width, dtype=np.float64), np.arange(height, dtype=np.float64))


def camera_to_display_maps(
    g: CollimatorGeometry, K_cam: NDArray[np.float64], width_px: int, height_px: int
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``cv2.remap`` maps: the display pixel each ideal (pinhole) camera pixel looks at."""
    x, y = _grid(width_px, height_px)
    u, v = display_pixels(g, (x - K_cam[0, 2]) / K_cam[0, 0], (y - K_cam[1, 2]) / K_cam[1, 1])
    return u.astype(np.float32), v.astype(np.float32)


def prewarp_maps(
    g: CollimatorGeometry, K_cam: NDArray[np.float64], width_px: int, height_px: int
) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """``cv2.remap`` maps of the pre-warp: for each display pixel (a ``width_px`` ×
    ``height_px`` panel), the rendered (ideal camera) pixel that belongs there."""
    u, v = _grid(width_px, height_px)
    x, y = field_directions(g, u, v)
    return (
        (K_cam[0, 0] * x + K_cam[0, 2]).astype(np.float32),
        (K_cam[1, 1] * y + K_cam[1, 2]).astype(np.float32),
    )


def remap_radiance(
    image: NDArray[np.floating],
    maps: tuple[NDArray[np.float32], NDArray[np.float32]],
    border: float = 0.0,
) -> NDArray[np.float32]:
    """Resample radiance (not flux: a pixel's étendue does not change) through ``maps``,
    bilinear, ``border`` outside the source (black: the renderer draws nothing there)."""
    return cv2.remap(
        np.asarray(image, dtype=np.float32),
        maps[0],
        maps[1],
        cv2.INTER_LINEAR,
        borderMode=cv2.BORDER_CONSTANT,
        borderValue=float(border),
    )
