"""Tests of the auto-shutter control law, alone and in the loop with the simulated camera."""

import numpy as np
import pytest

from dpu_interfaces.sim.camera import CameraModel, SimulatedCamera
from dpu_interfaces.sim.nso import detect_nsos
from dpu_interfaces.sim.shutter import AutoShutter
from renderer.scene import CameraIntrinsics

MAX_SATURATED_FRAMES = 3  # N: nucleus frames allowed to saturate over a whole fly-by


def test_constant_scene_converges_to_target_in_log_steps() -> None:
    """Validation Test Description: for a linear camera, peak = k·t; from t = 1 s with
    k·1 s = 100× target, the law must cut by max_step per frame (4×: log4(100) → 4 frames)
    and then hold the peak at the target to 1e-12."""
    law = AutoShutter()
    t = 1.0
    k = 50.0  # peak fraction per second
    history = []
    for _ in range(8):
        peak = min(k * t, 1.0)
        history.append(t)
        t = law.next_exposure_s(t, peak)
    assert history[1] == pytest.approx(1.0 / law.saturation_cut)
    assert k * t == pytest.approx(law.target_fraction, rel=1e-12)


def test_flyby_brightness_1e4_without_saturating_more_than_n_frames() -> None:
    """Validation Test Description: a point-like nucleus whose flux follows 1/r² along a
    straight fly-by (r from 10⁵ km to 10³ km at 70 km/s, 1 frame/s: a 10⁴× brightening) is
    imaged by the simulated camera with the shutter in the loop (peak from the DPU's
    brightest pixel). The nucleus may saturate in at most N = 3 frames (start-up included),
    the exposure must fall by 10⁴ ± a factor 2, and after start-up the peak stays within
    [0.25, 0.9] of full scale."""
    intr = CameraIntrinsics(width_px=32, height_px=32)
    model = CameraModel(intrinsics=intr, psf_sigma_px=1.0, hot_pixel_fraction=0.0)
    cam = SimulatedCamera(model, seed=9)
    law = AutoShutter()
    scene = np.zeros((32, 32))
    scene[16, 15] = 1.0
    peak_rate_per_radiance = 0.15 * model.electrons_per_radiance_s / model.gain_e_per_dn
    full = model.adc_max_dn - model.bias_dn
    # Radiance so that the faint end needs ~0.5 s to reach half scale.
    L0 = 0.5 * full / (0.5 * peak_rate_per_radiance)
    t_s, exposures, peaks, saturated = 1.0, [], [], 0
    for time_s in np.arange(-np.sqrt(1e5**2 - 1e3**2) / 70.0, 0.0, 1.0):
        r_km = np.hypot(1e3, 70.0 * time_s)
        frame = cam.expose(scene * L0 * (1e5 / r_km) ** 2, t_s)
        _, bright = detect_nsos(frame.image_dn)
        peak = (bright.value_dn - model.bias_dn) / full
        saturated += int(frame.saturated_px > 0)
        exposures.append(t_s)
        peaks.append(peak)
        t_s = law.next_exposure_s(t_s, peak)
    assert saturated <= MAX_SATURATED_FRAMES
    ratio = exposures[5] / exposures[-1]
    assert 0.5e4 < ratio < 2e4
    assert 0.25 <= min(peaks[5:]) and max(peaks[5:]) <= 0.9


def test_shutter_rejects_inconsistent_limits() -> None:
    """Validation Test Description: t_min ≥ t_max or a target above the saturation level
    must raise ValueError naming both values."""
    with pytest.raises(ValueError, match="t_min_s < t_max_s; got 1.0, 0.5"):
        AutoShutter(t_min_s=1.0, t_max_s=0.5)
    with pytest.raises(ValueError, match="target_fraction < saturation_fraction"):
        AutoShutter(target_fraction=0.99)
