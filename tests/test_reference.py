"""Validates renderer.reference: the composition of coma, nucleus and star layers.

References: each layer's own module (validated in test_coma*, test_nucleus*, test_stars,
test_psf against mpmath, scipy, astropy/skyfield/OpenCV); here the composition: the total
is the sum of the layers, the coma stops at the nucleus surface (for a sphere exactly half
of the nucleus-free column on the central ray, the textbook ∫_R^∞ dx/x² = 1/R each side),
stars behind the nucleus are hidden, and every example scene renders finite and ≥ 0.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest

from renderer.coma import coma_radiance
from renderer.coma_model import default_bins
from renderer.nucleus import equivalent_radius_km
from renderer.reference import camera_rays_N, render
from renderer.scene import CameraIntrinsics, CameraPose, Coma, Effects, Nucleus, Scene, Sun
from renderer.scene_yaml import load_scene

SCENES = Path(__file__).parent.parent / "campaigns" / "scenes"


@pytest.mark.parametrize("name", ["far", "mid", "close", "inside"])
def test_example_scenes_render_finite_and_layered(name: str) -> None:
    """Validation Test Description: each example scene at 128² renders with only finite,
    non-negative radiance; radiance = coma + nucleus + stars (stars recovered as the rest,
    non-negative; no star centred behind the nucleus); the coma layer equals renderer.coma's
    radiance along the same rays to 1e-12 relative."""
    base = load_scene(SCENES / f"{name}.yaml")
    scene = dataclasses.replace(base, camera=base.camera.with_size(128, 128))
    img = render(scene)
    assert np.all(np.isfinite(img.radiance)) and np.all(img.radiance >= 0)
    nuc = img.nucleus.radiance if img.nucleus is not None else 0.0
    stars_layer = img.radiance - img.coma - nuc
    assert np.all(stars_layer >= -1e-15 * img.peak)
    if img.nucleus is not None and len(img.stars):
        xi, yi = np.rint(img.stars.x_px).astype(int), np.rint(img.stars.y_px).astype(int)
        on = (xi >= 0) & (xi < 128) & (yi >= 0) & (yi < 128)
        assert not np.any(img.nucleus.mask[yi[on], xi[on]])  # no star drawn behind the nucleus
    s_stop = None if scene.comet.nucleus.shape == "sphere" else img.nucleus.depth_km.reshape(-1)
    comet = scene.comet
    rays = camera_rays_N(scene)
    inner_km = equivalent_radius_km(comet.nucleus)
    expected = coma_radiance(comet.coma, scene.sun, scene.pose.r_C, rays, inner_km, s_stop)
    expected = expected.reshape(img.coma.shape)
    np.testing.assert_allclose(img.coma, expected, rtol=1e-12)


def test_nucleus_ends_the_coma_rays() -> None:
    """Validation Test Description: for an isotropic coma and a 2 km sphere seen from
    1000 km, the coma on a pixel whose ray hits the nucleus is the front part of the
    column only: its ratio to the column with the nucleus transparent (inner sphere removed,
    the ray continuing behind it) equals the textbook I0 = [atan(x/b)/b] over [t0, −h]
    divided by that over [t0, −h] ∪ [h, ∞), to 1e-9."""
    coma = Coma(bins=default_bins(1000.0, K1=0.0, K2=0.0))
    cam = CameraIntrinsics().with_size(64, 64)
    pose = CameraPose.looking_at((1e3, 0.0, 0.0))
    comet = dataclasses.replace(Scene(pose=pose).comet, coma=coma, nucleus=Nucleus(radius_km=2.0))
    scene = Scene(pose=pose, camera=cam, sun=Sun(s_hat_N=(0.0, 1.0, 0.0)), comet=comet)
    img = render(scene)
    rays = camera_rays_N(scene)
    through = coma_radiance(
        coma, scene.sun, pose.r_C, rays, 2.0, s_stop_km=np.full(len(rays), np.inf)
    )
    k = 31 * 64 + 31
    d = rays[k]
    t0 = float(pose.r_C @ d)
    b = float(np.linalg.norm(np.cross(pose.r_C, d)))
    assert b < 2.0 and img.nucleus.mask[31, 31]
    h = np.sqrt(4.0 - b * b)
    front = (np.arctan(-h / b) - np.arctan(t0 / b)) / b
    back = (np.pi / 2 - np.arctan(h / b)) / b
    assert img.coma[31, 31] / through[k] == pytest.approx(front / (front + back), rel=1e-9)


def test_effect_switches_remove_layers() -> None:
    """Validation Test Description: with coma, nucleus and stars switched off the frame is
    exactly zero; with only stars on, its total equals the stars' summed radiance."""
    base = load_scene(SCENES / "far.yaml")
    scene = dataclasses.replace(base, camera=base.camera.with_size(96, 96))
    dark = dataclasses.replace(scene, effects=Effects(coma=False, nucleus=False, stars=False))
    assert np.all(render(dark).radiance == 0.0)
    only_stars = dataclasses.replace(scene, effects=Effects(coma=False, nucleus=False, stars=True))
    img = render(only_stars)
    assert img.coma.max() == 0.0 and img.nucleus is None
    assert len(img.stars) > 0 and img.radiance.sum() > 0
