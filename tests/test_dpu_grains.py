"""The simulated DPU against star fields contaminated by resolved dust grains (false stars,
false NSOs), the failure mode that made Rosetta's star trackers take dust for stars."""

from __future__ import annotations

import functools

import numpy as np
import pytest
from _dpu_grainfield import electrons_per_W_m2_nm, grain_scene, grain_star_field
from _dpu_starfield import add_noise, load_hipparcos, random_quaternions, render_star_field

from dpu_interfaces.sim.dpu import SimulatedDpu, make_processor
from dpu_interfaces.sim.stars_detect import detect_stars
from renderer.grains import GrainConfig, GrainSample, grain_streaks
from renderer.psf import splat_gaussian
from renderer.scene import NAVCAM


@functools.lru_cache(maxsize=1)
def _dpu() -> SimulatedDpu:
    return make_processor(*load_hipparcos(7.5), gain_e_per_dn=1.0, bias_dn=100.0)


def _false_detections(img: np.ndarray, xy: np.ndarray) -> int:
    det = detect_stars(img, 0.8, 5.0, 1.0)
    if len(det) == 0:
        return 0
    d = np.hypot(det.x_px[:, None] - xy[None, :, 0], det.y_px[:, None] - xy[None, :, 1])
    return int(np.sum(d.min(axis=1) > 2.0))


@pytest.mark.slow
def test_grains_at_300km_make_false_stars_but_none_is_locked() -> None:
    """Validation Test Description: on 6 NAVCAM Hipparcos fields (0.2 s, 10 e⁻ read noise)
    at 300 km from an active comet at 70 km/s, grains sampled from the coma model must give
    false star detections (> 0 in total, against ≤ 1 without grains on the same pointings),
    while lost-in-space still solves ≥ 5 of 6 and every locked star's HIP id is the
    catalogue star rendered within 2 px of it (no grain is identified as a star)."""
    dpu = _dpu()
    rng = np.random.default_rng(21)
    false_with = false_without = solved = 0
    for k, q in enumerate(random_quaternions(6, seed=13)):
        clean, xy0, _ = render_star_field(q, NAVCAM, rng)
        false_without += _false_detections(clean, xy0)
        img, xy, hip, _ = grain_star_field(q, 300.0, rng, grains=True)
        false_with += _false_detections(img, xy)
        dpu.reset()
        rep = dpu.process(k, img, 0)
        solved += rep.q_valid
        for s in rep.stars:
            d = np.hypot(xy[:, 0] - s.x_px, xy[:, 1] - s.y_px)
            assert d.min() < 2.0 and hip[np.argmin(d)] == s.catalogue_id
    assert false_with > 0 and false_without <= 1
    assert solved >= 5


def test_a_bright_streak_is_a_false_nso_and_not_a_star() -> None:
    """Validation Test Description: a 10 cm grain 3 km ahead streaking across a star field
    during the 0.2 s exposure must be reported by the DPU as an NSO centred on the streak
    (within its bounding box ± 3 px; a false NSO: no star is there), with the attitude still
    valid and no locked star on the streak (farther than 3 px from every streak sample)."""
    dpu = _dpu()
    dpu.reset()
    rng = np.random.default_rng(2)
    q = random_quaternions(1, seed=44)[0]
    scene = grain_scene(q, 300.0)
    cfg = GrainConfig(exposure_s=2e-4)
    r = scene.pose.r_C + scene.pose.dcm_CN.T @ np.array([0.0, 0.0, 3.0])
    st = grain_streaks(scene, GrainSample(np.zeros(1, np.int64), np.array([5]), r[None],
                                          np.array([3.0])), cfg)
    img, xy, _ = render_star_field(q, NAVCAM, rng)
    e = np.zeros((1024, 1024))
    # the streak's exposure-mean irradiance, collected over the DPU frame's 0.2 s
    splat_gaussian(e, st.sample_x_px, st.sample_y_px,
                   st.sample_irradiance_W_m2_nm * electrons_per_W_m2_nm(2e-4), 0.8)
    frame = np.clip(img.astype(np.float64) + add_noise(e, rng, 0.0, 0.0), 0, 65535)
    rep = dpu.process(0, frame.astype(np.uint16), 0)
    assert rep.q_valid
    x_lo, x_hi = st.sample_x_px.min() - 3, st.sample_x_px.max() + 3
    y_lo, y_hi = st.sample_y_px.min() - 3, st.sample_y_px.max() + 3
    on_streak = [n for n in rep.nsos if x_lo <= n.x_px <= x_hi and y_lo <= n.y_px <= y_hi]
    assert on_streak
    assert all(np.hypot(xy[:, 0] - n.x_px, xy[:, 1] - n.y_px).min() > 3 for n in on_streak)
    for s in rep.stars:
        assert np.hypot(st.sample_x_px - s.x_px, st.sample_y_px - s.y_px).min() > 3
