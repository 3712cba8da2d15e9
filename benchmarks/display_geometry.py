"""Geometric calibration of the stimulator: star centroid errors before and after.

A NAVCAM (1024², 5° field, 17.6″/px) behind a display whose collimator carries an injected
distortion (k1 0.8, p1 0.002, p2 −0.001: 2–3 px at the field corner) and misalignment (roll
600″, tip/tilt 40″/−30″, panel decentre (1.3, −0.7) px, magnification +0.2 %). The
calibration (``comet-hil calibrate-display``'s procedure: 961 spots through the loop's
driver and virtual display, the simulated camera's raw frames with noise, cv2.moments
centroids, homography + least-squares fit) gives the display geometry file; then a star
field (576 stars at sub-pixel positions) goes through the display path without and with the
pre-warp, and the stars' centroids on the camera's noise-free focal plane are compared with
their true pinhole pixels. ``centroid_rms_px_ideal`` is the same measurement on a perfect
bench: the floor of the rendering/resampling/centroiding itself.

Writes benchmarks/results/display_geometry.json and display_geometry.png (copied to
docs/images/ for the README). Runtime: well under a minute on an idle machine.
"""

from __future__ import annotations

import dataclasses
import json
import math
import os
import shutil
import time
from pathlib import Path

import numpy as np

from dpu_interfaces.sim.camera import CameraModel, SimulatedCamera
from harness.display.calibrate_geometry import (
    SpotSettings,
    calibrate_display_geometry,
    jittered_star_grid,
    sil_show_and_grab,
    star_field_errors_px,
)
from harness.display.geometry_calibration import Prewarp
from harness.orchestrator.chain import display_for_camera
from harness.scenario import CollimatorSettings, DisplaySettings
from renderer.scene import NAVCAM

RESULTS = Path(__file__).resolve().parent / "results"
IMAGES = Path(__file__).resolve().parent.parent / "docs" / "images"
ARCSEC = math.pi / (180 * 3600)
INJECTED = CollimatorSettings(
    distortion=(0.8, 0.0, 0.002, -0.001, 0.0),
    rotation_arcsec=(40.0, -30.0, 600.0),
    offset_px=(1.3, -0.7),
    scale=1.002,
)


def _rms(e: np.ndarray) -> float:
    return float(np.sqrt(np.nanmean(np.sum(e * e, axis=1))))


def _time_prewarp(prewarp: Prewarp, n: int, repeats: int = 5) -> dict[str, float]:
    """[ms] per frame: the CPU pre-warp (cv2.remap) and the GL pass (upload, draw, read)."""
    frame = np.random.default_rng(0).random((n, n)).astype(np.float32)
    t0 = time.perf_counter()
    for _ in range(repeats):
        prewarp.warp(frame)
    cpu_ms = 1e3 * (time.perf_counter() - t0) / repeats
    out = {"prewarp_cpu_ms": cpu_ms}
    try:
        from renderer.gl.context import create_context
        from renderer.gl.prewarp_pass import PrewarpPass

        ctx = create_context()
        with ctx:
            gl = PrewarpPass(ctx, *prewarp.maps, (n, n))
            gl.warp_array(frame)  # compile and first upload
            t0 = time.perf_counter()
            for _ in range(repeats):
                gl.warp_array(frame)
            out["prewarp_gl_roundtrip_ms"] = 1e3 * (time.perf_counter() - t0) / repeats
            out["gl_renderer"] = ctx.info.get("GL_RENDERER", "?")
            gl.release()
        ctx.release()
    except Exception as err:  # no GL here: the CPU figure stands alone
        out["gl_error"] = str(err)
    return out


def main() -> dict[str, object]:
    cam = NAVCAM
    n = cam.width_px
    perfect = display_for_camera(DisplaySettings(), cam)
    model = display_for_camera(DisplaySettings(collimator=INJECTED), cam)
    camera = SimulatedCamera(CameraModel(intrinsics=cam), seed=1)
    t0 = time.perf_counter()
    cal = calibrate_display_geometry(
        sil_show_and_grab(model, camera, seed=1), model, cam.K, cam.distortion, SpotSettings()
    )
    calibration_s = time.perf_counter() - t0
    RESULTS.mkdir(exist_ok=True)
    prewarp = Prewarp(cal, cam.K, (n, n))
    truth = jittered_star_grid(n, n, 40, 30, seed=3)
    focal = SimulatedCamera(CameraModel(intrinsics=cam), seed=0)
    err_raw = star_field_errors_px(model, focal, truth, None)
    err_cal = star_field_errors_px(model, focal, truth, prewarp)
    err_ideal = star_field_errors_px(perfect, focal, truth, None)
    res = cal.residuals_arcsec
    g, t = cal.geometry, model.geometry
    out: dict[str, object] = {
        "camera": f"NAVCAM {n}×{n}, {math.degrees(cam.fov_x_rad):.1f}° field, "
        f"{cam.ifov_rad / ARCSEC:.2f}″/px",
        "injected": dataclasses.asdict(INJECTED),
        "n_spots": len(cal.spots_uv_px),
        "n_stars": len(truth),
        "stars_found_calibrated": int(np.isfinite(err_cal[:, 0]).sum()),
        "centroid_rms_px_uncalibrated": _rms(err_raw),
        "centroid_max_px_uncalibrated": float(np.nanmax(np.hypot(*err_raw.T))),
        "centroid_rms_px_calibrated": _rms(err_cal),
        "centroid_max_px_calibrated": float(np.nanmax(np.hypot(*err_cal.T))),
        "centroid_rms_px_ideal": _rms(err_ideal),
        "residual_arcsec_rms": cal.residual_arcsec_rms,
        "residual_arcsec_max": float(np.max(np.hypot(res[:, 0], res[:, 1]))),
        "fitted": {
            "focal_px": [g.focal_px, t.focal_px],
            # the injected axis with the tip/tilt folded in (first order): what the fit sees
            "cu_px": [g.cu_px, t.cu_px + t.focal_px * t.rotvec_rad[1]],
            "cv_px": [g.cv_px, t.cv_px - t.focal_px * t.rotvec_rad[0]],
            "roll_arcsec": [g.rotvec_rad[2] / ARCSEC, t.rotvec_rad[2] / ARCSEC],
            "k1": [g.distortion[0], t.distortion[0]],
            "k2": [g.distortion[1], t.distortion[1]],
            "p1": [g.distortion[2], t.distortion[2]],
            "p2": [g.distortion[3], t.distortion[3]],
            "sigma": cal.sigma,
        },
        "calibration_s": calibration_s,
        **_time_prewarp(prewarp, n),
        "load_average_1min": os.getloadavg()[0],
    }
    (RESULTS / "display_geometry.json").write_text(json.dumps(out, indent=1))
    _table(out)
    _plot(truth, err_raw, err_cal, res, n)
    return out


def _table(out: dict[str, object]) -> None:
    print(f"{'quantity':34s} value")
    for k in (
        "n_spots",
        "n_stars",
        "centroid_rms_px_uncalibrated",
        "centroid_max_px_uncalibrated",
        "centroid_rms_px_calibrated",
        "centroid_max_px_calibrated",
        "centroid_rms_px_ideal",
        "residual_arcsec_rms",
        "residual_arcsec_max",
        "calibration_s",
        "prewarp_cpu_ms",
        "prewarp_gl_roundtrip_ms",
        "load_average_1min",
    ):
        v = out.get(k)
        print(f"{k:34s} {v:.4g}" if isinstance(v, float) else f"{k:34s} {v}")
    print(f"{'parameter':12s} {'fitted':>14s} {'injected':>14s}")
    fitted = out["fitted"]
    assert isinstance(fitted, dict)
    for k, v in fitted.items():
        if k != "sigma":
            print(f"{k:12s} {v[0]:14.6g} {v[1]:14.6g}")


def _plot(truth: np.ndarray, raw: np.ndarray, cal: np.ndarray, res: np.ndarray, n: int) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(1, 3, figsize=(15, 5))
    ax[0].quiver(
        truth[:, 0], truth[:, 1], raw[:, 0], raw[:, 1], angles="xy", scale_units="xy", scale=1 / 20
    )
    ax[0].set_title(f"uncalibrated: star errors ×20 (rms {_rms(raw):.2f} px)")
    ax[1].quiver(
        truth[:, 0],
        truth[:, 1],
        cal[:, 0],
        cal[:, 1],
        angles="xy",
        scale_units="xy",
        scale=1 / 2000,
    )
    ax[1].set_title(f"pre-warped: star errors ×2000 (rms {_rms(cal):.4f} px)")
    for a in ax[:2]:
        a.set_xlim(0, n)
        a.set_ylim(n, 0)
        a.set_aspect("equal")
        a.set_xlabel("x [px]")
        a.set_ylabel("y [px]")
    r = np.hypot(res[:, 0], res[:, 1])
    ax[2].hist(r, bins=40)
    ax[2].set_xlabel("calibration spot residual [arcsec]")
    ax[2].set_title(f"{len(r)} spots, rms {np.sqrt(np.mean(r * r)):.3f}″")
    fig.tight_layout()
    fig.savefig(RESULTS / "display_geometry.png", dpi=100)
    IMAGES.mkdir(parents=True, exist_ok=True)
    shutil.copy(RESULTS / "display_geometry.png", IMAGES / "display_geometry.png")
    plt.close(fig)


if __name__ == "__main__":
    main()
