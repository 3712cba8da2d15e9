"""Validates renderer.gl.layers: the star cone the GL frame projects its stars from, and the
radiance it hands over (clipped at 0, float64)."""

from __future__ import annotations

import dataclasses

import numpy as np

from renderer.gl.layers import field_stars
from renderer.scene import CameraPose
from renderer.scene_yaml import load_scene
from renderer.stars import project_stars

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def test_cone_stars_against_the_whole_catalogue() -> None:
    """Validation Test Description: along a camera that sweeps 40° in 0.5° steps at up to
    70 km/s (aberration) and on random attitudes, the stars projected from the kept cone
    are the whole catalogue's projection: the same HIP numbers in the same order, pixel
    positions equal to 1e-9 px, irradiances exactly (the cone is reused between frames)."""
    scene = load_scene(ROOT / "campaigns/scenes/close.yaml")
    scene = dataclasses.replace(scene, camera=scene.camera.with_size(256, 256))
    rng = np.random.default_rng(5)
    poses = [CameraPose.looking_at((0.0, 0.0, 0.0), (np.cos(a), np.sin(a), 0.2),
                                   v_CN_N_km_s=(70.0, 0.0, 0.0))
             for a in np.radians(np.arange(0.0, 40.0, 0.5))]
    poses += [CameraPose.looking_at((0.0, 0.0, 0.0), tuple(rng.normal(size=3)),
                                    v_CN_N_km_s=tuple(rng.normal(size=3) * 40))
              for _ in range(20)]
    seen = 0
    for pose in poses:
        s = dataclasses.replace(scene, pose=pose)
        full = project_stars(s)
        got = project_stars(s, catalogue=field_stars(s))
        np.testing.assert_array_equal(got.hip_id, full.hip_id)
        np.testing.assert_allclose(got.x_px, full.x_px, rtol=0, atol=1e-9)
        np.testing.assert_allclose(got.y_px, full.y_px, rtol=0, atol=1e-9)
        np.testing.assert_array_equal(got.irradiance_W_m2_nm, full.irradiance_W_m2_nm)
        seen += len(full)
    assert seen > 100


def test_radiance_clipped_then_widened_as_before() -> None:
    """Validation Test Description: render_gl_radiance clips the renderer's float32 frame
    at 0 and widens it; on a frame holding negatives, −0.0, +0.0, NaN, a subnormal and
    large values (a stand-in renderer returns it) the result equals, bit for bit, the
    former float64 form np.clip(radiance.astype(float64), 0, None) (the reference)."""
    from types import SimpleNamespace

    from renderer.gl.layers import render_gl_radiance
    from renderer.grains import GrainConfig
    from renderer.scene import Effects
    from renderer.tail import TailCache

    scene = load_scene(ROOT / "campaigns/scenes/close.yaml")
    scene = dataclasses.replace(scene, effects=Effects(stars=False))
    special = [-1.0, -0.0, 0.0, np.nan, 1e-45, 3.0e38, -np.inf, np.inf]
    rad = np.random.default_rng(1).normal(0.0, 1.0, (16, 24)).astype(np.float32)
    rad.reshape(-1)[: len(special)] = special
    fake = SimpleNamespace(render=lambda *a, **k: SimpleNamespace(radiance=rad.copy()))
    got = render_gl_radiance(
        fake, scene, tail_cache=TailCache(), grain_config=GrainConfig(exposure_s=0.01)  # type: ignore[arg-type]
    )
    want = np.clip(rad.astype(np.float64), 0.0, None)
    assert got.dtype == np.float64
    np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))
