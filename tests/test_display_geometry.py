"""Geometric calibration of the stimulator: the collimator model against OpenCV's, the fit
against the injected truth, and pre-warped star fields against their true field angles.

Outside references: ``cv2.projectPoints`` / ``cv2.undistortPoints`` (OpenCV's camera
model, which the collimator model claims to be) and the injected SIL geometry itself.
Camera: the NAVCAM's 5° field on a 256² grid (70.4″ per pixel).
"""

from __future__ import annotations

import dataclasses
import json
import math
from pathlib import Path
from types import SimpleNamespace

import cv2
import numpy as np
import pytest
import yaml

from dpu_interfaces.sim.camera import CameraModel, SimulatedCamera
from harness.cli import main
from harness.display.calibrate_geometry import (
    SpotSettings,
    calibrate_display_geometry,
    jittered_star_grid,
    sil_show_and_grab,
    spot_centroids,
    spot_radiance,
    star_field_errors_px,
)
from harness.display.geometry import CollimatorGeometry, display_pixels, field_directions
from harness.display.geometry_calibration import (
    GeometryCalibration,
    Prewarp,
    load_geometry,
    save_geometry,
)
from harness.display.model import DisplayError, DisplayModel
from harness.orchestrator.chain import ImageChain, display_for_camera
from harness.scenario import CollimatorSettings, DisplaySettings, load_scenario
from renderer.config_yaml import ConfigError
from renderer.scene import NAVCAM

ARCSEC = math.pi / (180 * 3600)  # [rad]
N = 256
CAM = NAVCAM.with_size(N, N)
CORNER_PX = math.hypot(N / 2, N / 2)  # [px] the field corner's distance from the axis
FLYBY = Path(__file__).resolve().parent.parent / "campaigns" / "scenarios" / "flyby_navcam.yaml"
# an injected collimator: 0.3 % radial distortion at the field corner, tangential terms,
# a 600″ roll, a panel decentre and a 0.2 % magnification error
INJECTED = CollimatorSettings(
    distortion=(0.8, 0.0, 0.002, -0.001, 0.0),
    rotation_arcsec=(0.0, 0.0, 600.0),
    offset_px=(1.3, -0.7),
    scale=1.002,
)


def _model(coll: CollimatorSettings, cam: object = CAM) -> DisplayModel:
    return display_for_camera(DisplaySettings(collimator=coll), cam)  # type: ignore[arg-type]


def _random_geometries(n: int) -> list[CollimatorGeometry]:
    rng = np.random.default_rng(20)
    return [
        CollimatorGeometry(
            focal_px=float(rng.uniform(2000, 12000)),
            cu_px=float(rng.uniform(100, 900)),
            cv_px=float(rng.uniform(100, 900)),
            rotvec_rad=tuple(rng.uniform(-1, 1, 3) * 1800 * ARCSEC),  # type: ignore[arg-type]
            distortion=(
                float(rng.uniform(-3, 3)),
                float(rng.uniform(-50, 50)),
                float(rng.uniform(-0.01, 0.01)),
                float(rng.uniform(-0.01, 0.01)),
                float(rng.uniform(-500, 500)),
            ),
        )
        for _ in range(n)
    ]


def _field(n: int = 400) -> np.ndarray:
    """Camera normalised coordinates across a 5° × 5° field (and its corners)."""
    t = math.tan(math.radians(2.5))
    return np.random.default_rng(3).uniform(-t, t, size=(n, 2))


def test_display_pixels_against_cv2_projectPoints() -> None:
    """Validation Test Description: the collimator model (rotation, Brown–Conrady
    distortion, focal and axis) equals ``cv2.projectPoints`` of the same directions with
    K = [[f, 0, c_u], [0, f, c_v], [0, 0, 1]], the rotation vector and tvec = 0, to 1e-8 px,
    for 20 random geometries over a 5° field."""
    xy = _field()
    d = np.column_stack([xy, np.ones(len(xy))])
    for g in _random_geometries(20):
        ref, _ = cv2.projectPoints(
            d, np.array(g.rotvec_rad), np.zeros(3), g.K, np.array(g.distortion)
        )
        u, v = display_pixels(g, xy[:, 0], xy[:, 1])
        np.testing.assert_allclose(np.column_stack([u, v]), ref.reshape(-1, 2), rtol=0, atol=1e-8)


def test_field_directions_against_cv2_undistortPoints() -> None:
    """Validation Test Description: the inverse (display pixel → camera normalised
    coordinates, Newton) equals OpenCV's iterative undistortion followed by the inverse
    rotation (``cv2.undistortPoints`` with R = Rᵀ, 200 iterations to 1e-15) to 1e-6 px
    (×1/f), and inverts :func:`display_pixels` to 1e-9 px, for 20 random geometries."""
    xy = _field()
    crit = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 200, 1e-15)
    for g in _random_geometries(20):
        u, v = display_pixels(g, xy[:, 0], xy[:, 1])
        uv = np.column_stack([u, v]).reshape(-1, 1, 2)
        ref = cv2.undistortPoints(uv, g.K, np.array(g.distortion), None, g.R.T, None, crit)
        x, y = field_directions(g, u, v)
        np.testing.assert_allclose(
            np.column_stack([x, y]), ref.reshape(-1, 2), rtol=0, atol=1e-6 / g.focal_px
        )
        np.testing.assert_allclose(np.column_stack([x, y]), xy, rtol=0, atol=1e-9 / g.focal_px)


def _calibrate(coll: CollimatorSettings, cam: object = CAM, seed: int = 1) -> GeometryCalibration:
    model = _model(coll, cam)
    camera = SimulatedCamera(CameraModel(intrinsics=cam), seed=seed)  # type: ignore[arg-type]
    return calibrate_display_geometry(
        sil_show_and_grab(model, camera, seed=seed),
        model,
        cam.K,  # type: ignore[attr-defined]
        cam.distortion,
        SpotSettings(),  # type: ignore[attr-defined]
    )


def test_calibration_recovers_injected_parameters_against_truth_within_4_sigma() -> None:
    """Validation Test Description: with a roll-only misalignment (the fitted model is then
    exact), the calibration through the virtual display and the noisy simulated camera —
    which has a distortion of its own, undone with its known intrinsics — recovers focal,
    axis, roll, k1, p1, p2 (and k2 = 0) within 4σ of the fit's own covariance; the spots'
    residuals are below 0.01 px rms (0.7″), the centroid noise floor of 50 %-full-well
    spots; and the errors are small in absolute terms too (axis < 0.01 px, the roll's
    error moves the field corner by < 0.01 px)."""
    cam = dataclasses.replace(CAM, distortion=(-0.5, 0.0, 0.001, 0.0005, 0.0))
    cal = _calibrate(INJECTED, cam)
    fit, true, s = cal.geometry, _model(INJECTED, cam).geometry, cal.sigma
    assert s is not None
    pairs = {
        "focal_px": (fit.focal_px, true.focal_px),
        "cu_px": (fit.cu_px, true.cu_px),
        "cv_px": (fit.cv_px, true.cv_px),
        "roll_rad": (fit.rotvec_rad[2], true.rotvec_rad[2]),
        "k1": (fit.distortion[0], true.distortion[0]),
        "k2": (fit.distortion[1], true.distortion[1]),
        "p1": (fit.distortion[2], true.distortion[2]),
        "p2": (fit.distortion[3], true.distortion[3]),
    }
    for name, (a, b) in pairs.items():
        assert abs(a - b) <= 4 * s[name], (
            f"{name}: fitted {a:.6g}, injected {b:.6g} ± {s[name]:.3g}"
        )
    assert abs(fit.cu_px - true.cu_px) < 0.01 and abs(fit.cv_px - true.cv_px) < 0.01
    assert abs(fit.rotvec_rad[2] - true.rotvec_rad[2]) * CORNER_PX < 0.01
    assert cal.residual_arcsec_rms < 0.01 * CAM.ifov_rad / ARCSEC


def test_calibrated_field_angles_against_injected_geometry_with_tip_tilt() -> None:
    """Validation Test Description: with a full misalignment (tip/tilt 40″, −30″ besides the
    roll, which the fit absorbs into the axis and tangential terms) the fitted display pixel
    → field angle map agrees with the injected one at every 4th display pixel of the area
    the spots cover within 0.02 px (1.4″) — a defensible fraction of the 0.05 px star
    budget (outside it the fit extrapolates)."""
    coll = dataclasses.replace(INJECTED, rotation_arcsec=(40.0, -30.0, 600.0))
    cal = _calibrate(coll)
    true = _model(coll).geometry
    lo, hi = cal.spots_uv_px.min(axis=0), cal.spots_uv_px.max(axis=0)
    u, v = np.meshgrid(np.arange(lo[0], hi[0] + 1, 4.0), np.arange(lo[1], hi[1] + 1, 4.0))
    xf, yf = field_directions(cal.geometry, u, v)
    xt, yt = field_directions(true, u, v)
    err_px = np.hypot(np.arctan(xf) - np.arctan(xt), np.arctan(yf) - np.arctan(yt)) / CAM.ifov_rad
    assert float(err_px.max()) < 0.02


def test_prewarped_star_field_lands_at_true_field_angles() -> None:
    """Validation Test Description: 36 stars at sub-pixel positions sent through the display
    path with the injected distortion and misalignment (tip/tilt included) land ≥ 1 px rms
    from their true field angles without the pre-warp (so the check can fail), and within
    0.05 px rms (0.1 px each) with the pre-warp of the fitted calibration; truth: the
    stars' ideal pinhole pixels, measured on the camera's noise-free focal plane."""
    coll = dataclasses.replace(INJECTED, rotation_arcsec=(40.0, -30.0, 600.0))
    cal = _calibrate(coll)
    model = _model(coll)
    camera = SimulatedCamera(CameraModel(intrinsics=CAM), seed=0)
    truth = jittered_star_grid(N, N, 40, 28, seed=5)
    raw = star_field_errors_px(model, camera, truth, None)
    warped = star_field_errors_px(model, camera, truth, Prewarp(cal, CAM.K, (N, N)))
    rms = lambda e: float(np.sqrt(np.mean(np.sum(e * e, axis=1))))  # noqa: E731
    assert not np.isnan(warped).any() and not np.isnan(raw).any()
    assert rms(raw) > 1.0
    assert rms(warped) <= 0.05
    assert float(np.hypot(warped[:, 0], warped[:, 1]).max()) <= 0.1


def test_image_chain_prewarps_between_render_and_drive_levels() -> None:
    """Validation Test Description: the loop's image chain, given the calibration, pre-warps
    the rendered frame before its drive levels and the virtual display (with the injected
    geometry): a rendered star field comes out of the chain within 0.05 px rms of where
    it was rendered; without the calibration it does not (≥ 1 px rms); truth: the rendered
    positions, centroided on the chain's output (the camera's ideal grid)."""
    coll = dataclasses.replace(INJECTED, rotation_arcsec=(40.0, -30.0, 600.0))
    cal = _calibrate(coll)
    truth = jittered_star_grid(N, N, 40, 28, seed=6)
    settings = DisplaySettings(collimator=coll)
    star_frame = spot_radiance(_model(coll), truth, 1.0, 1.0)
    errors = []
    for geometry in (None, cal):
        chain = ImageChain(CAM, settings, backend="reference", seed=0, geometry=geometry)
        chain._render = lambda *a, **k: star_frame  # type: ignore[method-assign]  # noqa: ARG005
        out = chain.frame(SimpleNamespace(camera=CAM), np.zeros(3), 1e-3)  # type: ignore[arg-type]
        found, ok = spot_centroids(out.shown, truth, 8)
        assert ok.all()
        errors.append(float(np.sqrt(np.mean(np.sum((found - truth) ** 2, axis=1)))))
    assert errors[0] > 1.0
    assert errors[1] <= 0.05


def test_calibration_file_round_trips_and_bad_files_are_refused(tmp_path: Path) -> None:
    """Validation Test Description: a written calibration reads back with the same model
    and residuals (JSON floats are exact); a file of another format, with a missing key
    or not JSON is refused with a DisplayError that names the file (and the key)."""
    cal = _calibrate(INJECTED)
    path = tmp_path / "geo.json"
    save_geometry(cal, path)
    back = load_geometry(path)
    assert back.geometry == cal.geometry
    np.testing.assert_array_equal(back.residuals_arcsec, cal.residuals_arcsec)
    doc = json.loads(path.read_text())
    assert doc["residual_arcsec_rms"] == pytest.approx(cal.residual_arcsec_rms, rel=1e-12)
    assert len(doc["spots"]) == len(cal.spots_uv_px)
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({**doc, "format": "something else"}))
    with pytest.raises(DisplayError, match="bad.json.*expected format"):
        load_geometry(bad)
    del doc["model"]["focal_px"]
    bad.write_text(json.dumps(doc))
    with pytest.raises(DisplayError, match="bad.json: missing key 'focal_px'"):
        load_geometry(bad)
    bad.write_text("{not json")
    with pytest.raises(DisplayError, match="bad.json: not a readable JSON"):
        load_geometry(bad)


def test_scenario_keys_validated_at_load_with_file_and_key(tmp_path: Path) -> None:
    """Validation Test Description: the defaults leave the display geometry the identity
    (the nominal bench, so existing runs are unchanged); a rotation beyond 1° and a
    calibration file that does not exist or does not parse are refused at load, each
    error naming the scenario file and the key; a radial distortion that folds the field
    is refused when the display is built for the camera (its field is known then)."""
    sc = load_scenario(FLYBY)
    assert display_for_camera(sc.display, CAM).ideal_geometry
    assert sc.display.geometry_calibration is None
    with pytest.raises(ConfigError, match=r"flyby_navcam.yaml.*display.collimator.rotation_arcsec"):
        load_scenario(FLYBY, {"display.collimator.rotation_arcsec": [0, 0, 7200]})
    missing = str(tmp_path / "nope.json")
    with pytest.raises(ConfigError, match=r"display.geometry_calibration.*no such file"):
        load_scenario(FLYBY, {"display.geometry_calibration": missing})
    folding = CollimatorSettings(distortion=(-300.0, 0.0, 0.0, 0.0, 0.0))  # folds at 1.9° off axis
    with pytest.raises(DisplayError, match="display.collimator.distortion.*monotonic"):
        _model(folding)
    junk = tmp_path / "junk.json"
    junk.write_text('{"format": "x"}')
    with pytest.raises(ConfigError, match=r"display.geometry_calibration.*expected format"):
        load_scenario(FLYBY, {"display.geometry_calibration": str(junk)})


def test_cli_calibrate_display_writes_the_file_the_scenario_then_names(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """Validation Test Description: ``comet-hil calibrate-display`` on a scenario with an
    injected collimator writes a calibration file (residual < 0.01 px rms, the recovered
    roll within 0.01 px at the field corner of the injected 600″) that a scenario's
    ``display.geometry_calibration`` then loads."""
    doc = yaml.safe_load(FLYBY.read_text())
    doc["scene"] = str(FLYBY.parent.parent / "scenes" / "close.yaml")
    doc["render"]["size_px"] = N
    doc["display"]["collimator"] = {
        "distortion": [0.8, 0.0, 0.002, -0.001, 0.0],
        "rotation_arcsec": [0.0, 0.0, 600.0],
        "offset_px": [1.3, -0.7],
    }
    sc = tmp_path / "sc.yaml"
    sc.write_text(yaml.safe_dump(doc))
    out = tmp_path / "geo.json"
    assert main(["calibrate-display", str(sc), "--out", str(out), "--frames", "2"]) == 0
    assert "residual" in capsys.readouterr().out
    cal = load_geometry(out)
    assert cal.residual_arcsec_rms < 0.01 * CAM.ifov_rad / ARCSEC
    assert abs(cal.geometry.rotvec_rad[2] - 600 * ARCSEC) * CORNER_PX < 0.01
    loaded = load_scenario(sc, {"display.geometry_calibration": str(out)})
    assert loaded.display.geometry_calibration == str(out)
