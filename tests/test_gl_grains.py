"""Validates renderer.gl's grain layer (the resolved grains' streak samples splatted by the
star pass, unoccluded) against the float64 reference renderer.grains.render_grains.

Close scene: NAVCAM (1024²) 300 km from the nucleus at 70 km/s, the active comet of
tests/_dpu_grainfield.py (A(0°)fρ = 10⁴ cm, sizes to 10 cm), grains sampled down to one
pixel's read noise in a 10 ms exposure; four seeded frames' grains drawn together so that
one image holds a dozen streaks of ~300–600 px.

Tolerances: pixel radiance to 1e-4 relative wherever the layer is above 1e-6 of its peak
(each sample is passed as its nearest pixel and a float32 offset from it, good to 3e-8 px,
and the erfc fit's 1.2e-7 keeps each splat's pixel mass to ~1e-6 of itself; the grain
splats use the reference's window, ⌈6σ⌉ + 1 px around the sample's pixel, so fringe
pixels see the same samples — measured max 4e-6), each streak's flux to 1e-5 and its
intensity-weighted
centroid to 0.01 px, against the reference image and, for streaks well inside the frame,
against the sum and irradiance-weighted mean of the streak's samples.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from _dpu_grainfield import READ_NOISE_E, electrons_per_W_m2_nm, grain_scene
from gl_fixtures import gl_errors, gl_renderer  # noqa: F401

from renderer.gl.frame import GLRenderer
from renderer.gl.star_pass import StarSplats
from renderer.grains import GrainConfig, GrainStreaks, grain_streaks, render_grains, sample_grains
from renderer.reference import render as reference_render
from renderer.scene import CameraPose, Effects, Scene

pytestmark = pytest.mark.gl

REL_TOL = 1e-4
FLOOR = 1e-6
FLUX_TOL = 1e-5
CENTROID_TOL_PX = 0.01
RANGE_KM = 300.0
T_EXP_S = 0.01


def close_scene(coma: bool = False, nucleus: bool = False) -> Scene:
    q = CameraPose.looking_at((0.0, -RANGE_KM, 0.0)).q_CN
    scene = grain_scene(np.asarray(q), RANGE_KM)
    return dataclasses.replace(
        scene, effects=Effects(coma=coma, nucleus=nucleus, stars=False, grains=True)
    )


def grain_config(scene: Scene, seed: int = 0) -> GrainConfig:
    noise = READ_NOISE_E / (electrons_per_W_m2_nm(T_EXP_S) * scene.camera.ifov_rad**2)
    return GrainConfig(exposure_s=T_EXP_S, noise_radiance=noise, seed=seed)


@pytest.fixture(scope="module")
def streaks() -> GrainStreaks:
    scene = close_scene()
    cfg = grain_config(scene)
    sample = sample_grains(scene, cfg, np.random.default_rng(2), n_frames=4)
    return grain_streaks(scene, sample, cfg)


def only(st: GrainStreaks, grain: int) -> GrainStreaks:
    k = st.sample_grain == grain
    return dataclasses.replace(
        st, sample_x_px=st.sample_x_px[k], sample_y_px=st.sample_y_px[k],
        sample_irradiance_W_m2_nm=st.sample_irradiance_W_m2_nm[k], sample_grain=st.sample_grain[k],
    )


def reference_layer(scene: Scene, st: GrainStreaks) -> np.ndarray:
    img = np.zeros((scene.camera.height_px, scene.camera.width_px))
    render_grains(scene, st, img)
    return img


def flux_and_centroid(img: np.ndarray, omega_sr: float) -> tuple[float, float, float]:
    yy, xx = np.indices(img.shape)
    total = float(img.sum())
    return total * omega_sr, float((img * xx).sum() / total), float((img * yy).sum() / total)


def test_grain_layer_against_render_grains(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    streaks: GrainStreaks,
) -> None:
    """Validation Test Description: the GL image of a dozen grain streaks at 300 km (coma,
    nucleus, stars off) equals renderer.grains.render_grains (float64 pixel-integrated
    Gaussians, scipy erf) to 1e-4 relative wherever the layer is above 1e-6 of its peak."""
    scene = close_scene()
    assert np.unique(streaks.sample_grain).size >= 8 and streaks.sample_x_px.size > 1000
    ref = reference_layer(scene, streaks)
    got = gl_renderer.render(scene, grains=streaks).radiance.astype(np.float64)
    sel = ref > FLOOR * ref.max()
    assert np.max(np.abs(got[sel] - ref[sel]) / ref[sel]) <= REL_TOL
    assert np.all(got[~sel] <= FLOOR * ref.max() * (1 + REL_TOL))


def test_streak_flux_and_centroid_per_grain(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    streaks: GrainStreaks,
) -> None:
    """Validation Test Description: each grain's streak drawn alone: its GL flux ΣL·Ω
    equals the float64 reference image's to 1e-5 and its intensity-weighted centroid is
    within 0.01 px of the reference's; for streaks whose samples all lie ≥ 8 px inside the
    frame, the flux also equals the samples' summed irradiance to 1e-5 and the centroid
    their irradiance-weighted mean position within 0.01 px."""
    scene = close_scene()
    cam = scene.camera
    omega = cam.ifov_rad**2
    inside_checked = 0
    for g in np.unique(streaks.sample_grain):
        st = only(streaks, int(g))
        got = gl_renderer.render(scene, grains=st).radiance.astype(np.float64)
        f_gl, x_gl, y_gl = flux_and_centroid(got, omega)
        f_ref, x_ref, y_ref = flux_and_centroid(reference_layer(scene, st), omega)
        assert abs(f_gl / f_ref - 1.0) <= FLUX_TOL
        assert abs(x_gl - x_ref) <= CENTROID_TOL_PX and abs(y_gl - y_ref) <= CENTROID_TOL_PX
        x, y, e = st.sample_x_px, st.sample_y_px, st.sample_irradiance_W_m2_nm
        if x.min() >= 8 and y.min() >= 8 and x.max() <= cam.width_px - 9 and (
            y.max() <= cam.height_px - 9
        ):
            inside_checked += 1
            assert abs(f_gl / e.sum() - 1.0) <= FLUX_TOL
            assert abs(x_gl - (e * x).sum() / e.sum()) <= CENTROID_TOL_PX
            assert abs(y_gl - (e * y).sum() / e.sum()) <= CENTROID_TOL_PX
    assert inside_checked >= 2


def test_grains_in_front_of_the_nucleus_are_not_hidden(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
) -> None:
    """Validation Test Description: with the nucleus on (its disc ~80 px in radius at the
    frame's centre), grain samples on the disc add their full flux (1e-5 of their summed
    irradiance; the grains lie between the camera and the nucleus, as in the reference,
    which does not occlude them), while the same points drawn as stars are hidden (the
    image is bit-identical to the star-free one)."""
    scene = close_scene(nucleus=True)
    bare = gl_renderer.render(scene)
    assert bare.nucleus_mask[512, 490:530].all()
    x = np.linspace(495.0, 525.0, 61)
    y = np.full_like(x, 511.3)
    e = np.full_like(x, 1e-11)  # bright against the disc: its float32 rounding is negligible
    z = np.zeros(x.size)
    st = GrainStreaks(z[:1], z[:1], z[:1], z[:1], np.array([e.sum()]), x, y, e,
                      np.zeros(x.size, dtype=np.int64))
    added = gl_renderer.render(scene, grains=st).radiance.astype(np.float64) - bare.radiance
    assert abs(added.sum() * scene.camera.ifov_rad**2 / e.sum() - 1.0) <= FLUX_TOL
    stars_scene = dataclasses.replace(
        scene, effects=dataclasses.replace(scene.effects, stars=True, grains=False))
    as_stars = gl_renderer.render(stars_scene, stars=StarSplats.of(x, y, e)).radiance
    np.testing.assert_array_equal(as_stars, gl_renderer.render(stars_scene).radiance)


def test_close_frame_with_grains_against_reference_render(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
) -> None:
    """Validation Test Description: the full 300 km frame (coma on, grains on; the grains
    sampled with the GrainConfig's seed as renderer.reference.render samples them, which is
    what the image chain's GL branch does) equals renderer.reference.render(scene,
    grain_config=…) to 1e-4 relative wherever it is above 1e-6 of its peak; the grains the
    GL frame adds over its grain-free frame equal the reference's grain layer
    (render_grains of the streaks it returns, the same samples) to 1e-3 of that layer's
    peak (the grains are ~1e-4 of the coma there: float32 rounding of the coma sets this)."""
    scene = close_scene(coma=True)
    cfg = grain_config(scene, seed=5)
    ref = reference_render(scene, grain_config=cfg)
    sample = sample_grains(scene, cfg, np.random.default_rng(cfg.seed))
    st = grain_streaks(scene, sample, cfg)
    assert ref.grains is not None and ref.grains.sample_x_px.size > 0
    np.testing.assert_array_equal(ref.grains.sample_x_px, st.sample_x_px)
    got = gl_renderer.render(scene, grains=st).radiance.astype(np.float64)
    sel = ref.radiance > FLOOR * ref.radiance.max()
    assert np.max(np.abs(got[sel] - ref.radiance[sel]) / ref.radiance[sel]) <= REL_TOL
    added = got - gl_renderer.render(scene).radiance.astype(np.float64)
    layer = reference_layer(scene, ref.grains)
    assert np.max(np.abs(added - layer)) <= 1e-3 * layer.max()
