"""Test-only helper: Hipparcos star fields contaminated by the renderer's resolved grains.

Stars as in :mod:`_dpu_starfield` (cv2.projectPoints, pixel-integrated Gaussians); grains
sampled by :mod:`renderer.grains` at the camera's position in the coma, their streaks
converted to photo-electrons with the same aperture, band and throughput as the stars, all
summed before shot and read noise.
"""

from __future__ import annotations

import math

import numpy as np
from _dpu_starfield import (
    BAND_NM,
    THROUGHPUT,
    add_noise,
    load_hipparcos,
    project_catalogue,
    render_psfs,
    star_electrons,
)
from numpy.typing import NDArray

from renderer.coma_model import default_bins
from renderer.grains import GrainConfig, grain_streaks, sample_grains
from renderer.psf import splat_gaussian
from renderer.radiometry import photon_energy_J
from renderer.scene import NAVCAM, CameraPose, Coma, Comet, Scene, Sun

READ_NOISE_E = 10.0
# An active comet (A(0°)fρ = 10⁴ cm) whose size distribution reaches 10 cm: the grains that
# stay above the noise while streaking at fly-by speed.
GRAIN_BINS = default_bins(1e4, radii_um=(1.0, 10.0, 100.0, 1e3, 1e4, 1e5))


def grain_scene(q_CN: NDArray[np.float64], range_km: float, v_km_s: float = 70.0) -> Scene:
    """NAVCAM at closest approach (nucleus on −y, moving along +x), attitude ``q_CN``."""
    pose = CameraPose(r_CN_N_km=(0.0, -range_km, 0.0), q_CN=tuple(float(c) for c in q_CN),
                      v_CN_N_km_s=(v_km_s, 0.0, 0.0))
    return Scene(pose=pose, camera=NAVCAM, sun=Sun(s_hat_N=(1.0, 0.0, 0.0)),
                 comet=Comet(coma=Coma(bins=GRAIN_BINS)))


def electrons_per_W_m2_nm(t_exp_s: float) -> float:
    """Photo-electrons per (W m⁻² nm⁻¹) of irradiance at the aperture in one exposure."""
    return NAVCAM.aperture_area_m2 * BAND_NM * THROUGHPUT * t_exp_s / photon_energy_J(550.0)


def grain_star_field(
    q_CN: NDArray[np.float64], range_km: float, rng: np.random.Generator, grains: bool,
    t_exp_s: float = 0.2, mag_limit: float = 8.0, psf_sigma_px: float = 0.8,
) -> tuple[NDArray[np.uint16], NDArray[np.float64], NDArray[np.int64], int]:
    """Noisy frame [DN], true star positions and HIP ids, and the number of grains drawn."""
    cam = NAVCAM
    u, ids, mags = load_hipparcos(mag_limit)
    xy, inside = project_catalogue(q_CN, cam, u)
    e = render_psfs((cam.height_px, cam.width_px), xy[inside, 0], xy[inside, 1],
                    star_electrons(mags[inside], cam, t_exp_s), psf_sigma_px)
    n_grains = 0
    if grains:
        scene = grain_scene(q_CN, range_km)
        k = electrons_per_W_m2_nm(t_exp_s)
        omega = cam.ifov_rad**2
        noise = READ_NOISE_E / (k * omega)  # one pixel's read noise as a radiance
        cfg = GrainConfig(exposure_s=t_exp_s, noise_radiance=noise)
        sample = sample_grains(scene, cfg, rng)
        st = grain_streaks(scene, sample, cfg)
        n_grains = len(sample)
        if st.sample_x_px.size:
            splat_gaussian(e, st.sample_x_px, st.sample_y_px, st.sample_irradiance_W_m2_nm * k,
                           psf_sigma_px)
    assert math.isfinite(float(e.sum()))
    return add_noise(e, rng, READ_NOISE_E), xy[inside], ids[inside], n_grains
