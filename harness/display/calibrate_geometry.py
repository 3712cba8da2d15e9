"""Geometric calibration of the stimulator: show spots, centroid them, fit the collimator.

Procedure (``comet-hil calibrate-display``):

1. a grid of Gaussian spots (σ ``spot_sigma_px`` display px, at integer display pixels) is
   mapped to drive levels by the loop's own :class:`~harness.display.driver.DisplayDriver`
   and shown through a display sink — the virtual display in SIL, the HDMI window on a bench;
2. the camera's raw frames (averaged over ``n_frames``) are centroided around each spot:
   the peak inside a search box, then the intensity-weighted centroid of a
   (2h + 1)² window after subtracting the median of its border (``cv2.moments``: m10/m00,
   m01/m00). Without a threshold the centroid of a Gaussian of σ ≳ 1 px has no pixel-phase
   bias (< 1e-6 px); the noise only scatters it;
3. each centroid is undistorted with the camera's own (known) intrinsics
   (``cv2.undistortPoints``) into camera normalised coordinates;
4. the display pixel → field direction model of :mod:`harness.display.geometry` is fitted:
   a homography (``cv2.findHomography``) gives the start (focal, axis, roll), then
   ``scipy.optimize.least_squares`` (Levenberg–Marquardt) fits focal, axis (c_u, c_v),
   roll and the distortion (k1, k2, p1, p2, optionally k3) to the display-plane residuals.
   Tip and tilt are not fitted: to second order in the field angle they are the axis shift
   (:mod:`harness.display.geometry`); the 1σ of each parameter is √diag((JᵀJ)⁻¹)·s.

Assumptions and limitations: spots far enough apart that each search box holds one (the
spacing ≥ 4 × the largest expected displacement); the camera is fixed for the procedure
(no jitter between frames); the camera's intrinsics are known.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.optimize import least_squares

from dpu_interfaces.sim.camera import SimulatedCamera
from harness.display.calibration import nominal_calibration
from harness.display.driver import DisplayDriver
from harness.display.geometry import CollimatorGeometry, display_pixels
from harness.display.geometry_calibration import GeometryCalibration, Prewarp
from harness.display.model import DisplayError, DisplayModel
from harness.display.virtual_sink import VirtualDisplaySink

__all__ = [
    "SpotSettings",
    "calibrate_display_geometry",
    "sil_show_and_grab",
    "fit_geometry",
    "jittered_star_grid",
    "spot_centroids",
    "spot_grid",
    "spot_radiance",
    "star_field_errors_px",
]

ShowAndGrab = Callable[[NDArray[np.float64]], NDArray[np.floating]]
"""Shows a display radiance frame (through the driver and a sink), returns a raw frame [DN]."""

_CENTROID_HALF_PX = 5  # ±5 px: > 3.5σ of a spot of σ 1.2 px through a 0.8 px PSF
_MIN_SPOTS = 12
# cv2.undistortPoints runs 5 iterations unless told: iterate to 1e-12 px instead
_UNDISTORT = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


@dataclass(frozen=True, slots=True)
class SpotSettings:
    spacing_px: int = 32  # [display px] between spot centres
    margin_px: int = 24  # [display px] from the panel's edge
    spot_sigma_px: float = 1.2  # [display px]
    peak_fraction: float = 0.9  # of the display's maximum radiance
    n_frames: int = 4  # raw frames averaged
    fit_k3: bool = False  # a narrow field cannot tell k3 from k2


def spot_grid(model: DisplayModel, spacing_px: int, margin_px: int) -> NDArray[np.float64]:
    """(N, 2) display pixels (u, v) of a centred square grid of spots."""

    def axis(n: int) -> NDArray[np.float64]:
        k = (n - 1 - 2 * margin_px) // spacing_px
        if k < 2:
            raise DisplayError(
                f"a {n}-px display holds no 3 spots {spacing_px} px apart inside a "
                f"{margin_px}-px margin"
            )
        start = round((n - 1 - k * spacing_px) / 2)
        return start + spacing_px * np.arange(k + 1, dtype=np.float64)

    u, v = np.meshgrid(axis(model.width_px), axis(model.height_px))
    return np.stack([u.ravel(), v.ravel()], axis=1)


def spot_radiance(
    model: DisplayModel, spots_uv: NDArray[np.float64], sigma_px: float, peak: float
) -> NDArray[np.float64]:
    """A display radiance frame [W m⁻² sr⁻¹ nm⁻¹]: black plus a Gaussian of peak ``peak``
    centred on each (sub-pixel) spot, sampled at pixel centres."""
    img = np.full((model.height_px, model.width_px), model.black_radiance)
    h = int(np.ceil(5 * sigma_px))
    o = np.arange(-h, h + 1, dtype=np.float64)
    for u, v in np.asarray(spots_uv, dtype=np.float64):
        iu, iv = round(u), round(v)
        gx = np.exp(-0.5 * ((o - (u - iu)) / sigma_px) ** 2)
        gy = np.exp(-0.5 * ((o - (v - iv)) / sigma_px) ** 2)
        img[iv - h : iv + h + 1, iu - h : iu + h + 1] += (peak - model.black_radiance) * np.outer(
            gy, gx
        )
    return img


def spot_centroids(
    frame: NDArray[np.floating],
    expected_xy: NDArray[np.float64],
    search_half_px: int,
    half_px: int = _CENTROID_HALF_PX,
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """(N, 2) intensity-weighted centroids [raw camera px] near each expected position, and
    which were found (the window inside the frame, a positive background-subtracted sum)."""
    img = np.asarray(frame, dtype=np.float32)
    h_img, w_img = img.shape
    out = np.full((len(expected_xy), 2), np.nan)
    ok = np.zeros(len(expected_xy), dtype=bool)
    s = search_half_px
    for i, (ex, ey) in enumerate(np.rint(expected_xy).astype(int)):
        if not (s <= ex < w_img - s and s <= ey < h_img - s):
            continue
        box = img[ey - s : ey + s + 1, ex - s : ex + s + 1]
        py, px = np.unravel_index(int(np.argmax(box)), box.shape)
        cx, cy = ex - s + int(px), ey - s + int(py)
        if not (half_px <= cx < w_img - half_px and half_px <= cy < h_img - half_px):
            continue
        win = img[cy - half_px : cy + half_px + 1, cx - half_px : cx + half_px + 1]
        border = np.concatenate([win[0], win[-1], win[1:-1, 0], win[1:-1, -1]])
        m = cv2.moments(win - np.float32(np.median(border)))
        if m["m00"] <= 0:
            continue
        out[i] = (cx - half_px + m["m10"] / m["m00"], cy - half_px + m["m01"] / m["m00"])
        ok[i] = True
    return out, ok


def _geometry(p: NDArray[np.float64], fit_k3: bool) -> CollimatorGeometry:
    k3 = float(p[8]) if fit_k3 else 0.0
    return CollimatorGeometry(
        focal_px=float(p[0]),
        cu_px=float(p[1]),
        cv_px=float(p[2]),
        rotvec_rad=(0.0, 0.0, float(p[3])),
        distortion=(float(p[4]), float(p[5]), float(p[6]), float(p[7]), k3),
    )


_PARAM_NAMES = ("focal_px", "cu_px", "cv_px", "roll_rad", "k1", "k2", "p1", "p2", "k3")


def fit_geometry(
    spots_uv: NDArray[np.float64], xy_C: NDArray[np.float64], fit_k3: bool = False
) -> tuple[CollimatorGeometry, dict[str, float]]:
    """The collimator model (display px of camera normalised coordinates ``xy_C``) that
    fits the shown spots ``spots_uv``, and the 1σ of its parameters (module doc, step 4)."""
    uv = np.asarray(spots_uv, dtype=np.float64)
    xy = np.asarray(xy_C, dtype=np.float64)
    if len(uv) < _MIN_SPOTS:
        raise DisplayError(f"a geometry fit needs >= {_MIN_SPOTS} spots; got {len(uv)}")
    H, _ = cv2.findHomography(xy, uv, 0)
    if H is None:
        raise DisplayError("no homography fits the spots (degenerate spot positions)")
    H = H / H[2, 2]
    f0 = float(np.sqrt(abs(np.linalg.det(H[:2, :2]))))
    roll0 = float(np.arctan2(H[1, 0] - H[0, 1], H[0, 0] + H[1, 1]))
    p0 = np.array([f0, H[0, 2], H[1, 2], roll0, 0, 0, 0, 0] + ([0.0] if fit_k3 else []))

    def residual(p: NDArray[np.float64]) -> NDArray[np.float64]:
        u, v = display_pixels(_geometry(p, fit_k3), xy[:, 0], xy[:, 1])
        return np.concatenate([u - uv[:, 0], v - uv[:, 1]])

    sol = least_squares(residual, p0, method="lm", x_scale="jac", xtol=1e-15, ftol=1e-15)
    dof = max(sol.fun.size - sol.x.size, 1)
    s2 = float(sol.fun @ sol.fun) / dof
    try:
        cov = np.linalg.inv(sol.jac.T @ sol.jac) * s2
        sig = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        sig = np.full(sol.x.size, np.nan)
    return _geometry(sol.x, fit_k3), dict(zip(_PARAM_NAMES, map(float, sig), strict=False))


def calibrate_display_geometry(
    show_and_grab: ShowAndGrab,
    model: DisplayModel,
    camera_K: NDArray[np.float64],
    camera_distortion: tuple[float, ...] = (0.0, 0.0, 0.0, 0.0, 0.0),
    settings: SpotSettings = SpotSettings(),
) -> GeometryCalibration:
    """Run the procedure (module doc) through ``show_and_grab`` and return the fit."""
    spots = spot_grid(model, settings.spacing_px, settings.margin_px)
    frame = spot_radiance(
        model, spots, settings.spot_sigma_px, settings.peak_fraction * model.max_radiance
    )
    raw = np.mean([show_and_grab(frame) for _ in range(settings.n_frames)], axis=0)
    K = np.asarray(camera_K, dtype=np.float64)
    dist = np.asarray(camera_distortion, dtype=np.float64)
    # where each spot shows on the nominal bench (identity geometry), in raw camera pixels
    nominal = CollimatorGeometry(
        1.0 / model.ifov_rad, (model.width_px - 1) / 2, (model.height_px - 1) / 2
    )
    x0 = (spots[:, 0] - nominal.cu_px) / nominal.focal_px
    y0 = (spots[:, 1] - nominal.cv_px) / nominal.focal_px
    pts = np.stack([x0, y0, np.ones_like(x0)], axis=1)
    expected, _ = cv2.projectPoints(pts, np.zeros(3), np.zeros(3), K, dist)
    centroids, ok = spot_centroids(raw, expected.reshape(-1, 2), settings.spacing_px // 4)
    if ok.sum() < _MIN_SPOTS:
        raise DisplayError(
            f"found {int(ok.sum())} of {len(spots)} calibration spots in the camera frame "
            f"(need >= {_MIN_SPOTS}): is the display visible to the camera?"
        )
    xy_C = cv2.undistortPoints(
        centroids[ok].reshape(-1, 1, 2), K, dist, None, None, None, _UNDISTORT
    ).reshape(-1, 2)
    geometry, sigma = fit_geometry(spots[ok], xy_C, settings.fit_k3)
    return GeometryCalibration(
        geometry=geometry,
        display_size_px=(model.width_px, model.height_px),
        spots_uv_px=spots[ok],
        measured_xy_C=xy_C.astype(np.float64),
        camera_K=K,
        camera_distortion=tuple(float(k) for k in dist),
        sigma=sigma,
    )


def sil_show_and_grab(
    model: DisplayModel, camera: SimulatedCamera, full_well_fraction: float = 0.5, seed: int = 0
) -> ShowAndGrab:
    """The SIL bench: the loop's driver (nominal radiometric calibration, the model's
    dither) and virtual display (with the model's injected collimator geometry) in front of
    the simulated camera, exposed so the brightest spot fills ``full_well_fraction`` of a
    pixel's well at most."""
    driver = DisplayDriver(model, nominal_calibration(model), seed=seed)
    sink = VirtualDisplaySink(model, camera.model.intrinsics)

    def show_and_grab(radiance: NDArray[np.float64]) -> NDArray[np.floating]:
        shown = sink.show(driver.drive_levels(radiance))
        m = camera.model
        exposure_s = (
            full_well_fraction * m.full_well_e / (m.electrons_per_radiance_s * float(np.max(shown)))
        )
        return camera.expose(shown, exposure_s).image_dn.astype(np.float64)

    return show_and_grab


def jittered_star_grid(
    width_px: int, height_px: int, spacing_px: int, margin_px: int, seed: int = 0
) -> NDArray[np.float64]:
    """(N, 2) sub-pixel star positions: a grid ``spacing_px`` apart, each moved by a seeded
    uniform offset of up to a quarter spacing (so every pixel phase is sampled)."""
    rng = np.random.default_rng(seed)
    xs = np.arange(margin_px, width_px - margin_px, spacing_px, dtype=np.float64)
    ys = np.arange(margin_px, height_px - margin_px, spacing_px, dtype=np.float64)
    x, y = np.meshgrid(xs, ys)
    xy = np.stack([x.ravel(), y.ravel()], axis=1)
    return xy + rng.uniform(-spacing_px / 4, spacing_px / 4, size=xy.shape)


def star_field_errors_px(
    model: DisplayModel,
    camera: SimulatedCamera,
    truth_xy: NDArray[np.float64],
    prewarp: Prewarp | None,
    sigma_px: float = 1.0,
    search_half_px: int = 8,
) -> NDArray[np.float64]:
    """(N, 2) measured − true ideal camera pixel of stars rendered at ``truth_xy`` and sent
    through the loop's display path (pre-warp if any → drive levels → virtual display with
    the model's geometry) to the camera's noise-free focal plane (its distortion and PSF),
    centroided (:func:`spot_centroids`) and undistorted with the camera's intrinsics: the
    geometric error of the stimulator alone (NaN: a star not found)."""
    cam = camera.model.intrinsics
    rendered = spot_radiance(model, truth_xy, sigma_px, 0.5 * model.max_radiance)
    shown_frame = rendered if prewarp is None else prewarp.warp(rendered).astype(np.float64)
    driver = DisplayDriver(model, nominal_calibration(model), seed=0)
    sink = VirtualDisplaySink(model, cam)
    shown = sink.show(driver.drive_levels(np.maximum(shown_frame, model.black_radiance)))
    optical = camera.optical_image(shown, 1e-3, np.zeros(3))
    K, dist = cam.K, np.asarray(cam.distortion, dtype=np.float64)
    pts = np.stack([(truth_xy[:, 0] - K[0, 2]) / K[0, 0], (truth_xy[:, 1] - K[1, 2]) / K[1, 1]])
    expected, _ = cv2.projectPoints(
        np.vstack([pts, np.ones(len(truth_xy))]).T, np.zeros(3), np.zeros(3), K, dist
    )
    found, ok = spot_centroids(optical, expected.reshape(-1, 2), search_half_px)
    err = np.full(truth_xy.shape, np.nan)
    if ok.any():
        ideal = cv2.undistortPoints(
            found[ok].reshape(-1, 1, 2), K, dist, None, None, K, _UNDISTORT
        ).reshape(-1, 2)
        err[ok] = ideal - truth_xy[ok]
    return err
