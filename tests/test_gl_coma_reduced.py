"""Validates the GL renderer's skips: the reduced-rate coma (renderer.gl.coma_reduced)
against its own per-pixel pass, and the flux-equivalent disc that ``nucleus_mesh`` off
draws instead of the mesh."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from gl_fixtures import gl_errors, gl_renderer  # noqa: F401

from renderer.gl.frame import GLRenderer, disc_irradiance_W_m2_nm
from renderer.gl.nucleus_mesh import nucleus_mesh
from renderer.scene import CameraPose, Scene
from renderer.scene_yaml import load_scene

ROOT = __import__("pathlib").Path(__file__).resolve().parents[1]


def _scene(name: str, size: int, **effects: bool) -> Scene:
    scene = load_scene(ROOT / f"campaigns/scenes/{name}.yaml")
    fx = dataclasses.replace(scene.effects, stars=False, tail=False, grains=False, **effects)
    return dataclasses.replace(scene, camera=scene.camera.with_size(size, size), effects=fx)


@pytest.mark.parametrize("name", ["far", "mid", "close"])
@pytest.mark.parametrize("shadow", [False, True])
def test_reduced_rate_coma_against_every_pixel(
    gl_renderer: GLRenderer, name: str, shadow: bool  # noqa: F811
) -> None:
    """Validation Test Description: with ``coma_per_pixel`` off and a tolerance of 1e-4 of
    the frame's peak, the reduced-rate frame (lattice, cell test, exact failed cells)
    differs from the per-pixel frame by at most the tolerance in every pixel (the cell
    test's a posteriori estimate is a quarter of it), nucleus and shadow included; and it
    does interpolate: most pixels are not the per-pixel values."""
    full_scene = _scene(name, 256, shadow=shadow)
    full = gl_renderer.render(full_scene, read_geometry=False).radiance.astype(np.float64)
    tol = 1e-4 * float(full.max())
    reduced_scene = _scene(name, 256, shadow=shadow, coma_per_pixel=False)
    got = gl_renderer.render(reduced_scene, read_geometry=False,
                             coma_tolerance=tol).radiance.astype(np.float64)
    err = np.abs(got - full)
    assert float(err.max()) <= tol
    assert np.count_nonzero(err > 0) > 0.5 * err.size


def test_reduced_rate_needs_a_tolerance(gl_renderer: GLRenderer) -> None:  # noqa: F811
    """Validation Test Description: ``coma_per_pixel`` off without a tolerance integrates
    every pixel: the frame equals the per-pixel one exactly."""
    full = gl_renderer.render(_scene("mid", 64), read_geometry=False).radiance
    got = gl_renderer.render(_scene("mid", 64, coma_per_pixel=False),
                             read_geometry=False).radiance
    np.testing.assert_array_equal(got, full)


def test_nucleus_mesh_off_draws_the_flux_equivalent_disc(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    """Validation Test Description: with ``nucleus_mesh`` off and the coma off, the frame's
    flux (Σ radiance · pixel solid angle) is the mesh's disc-integrated irradiance
    (renderer.gl.frame.disc_irradiance_W_m2_nm, float64) within 1e-4, although the
    67P-like nucleus spans ~30 px here; and no mesh pass is built for it (building one
    fails the test)."""
    scene = _scene("close", 128, coma=False, nucleus_mesh=False)
    scene = dataclasses.replace(scene, pose=CameraPose.looking_at((0.0, 500.0, 50.0)))
    import renderer.gl.frame as gl_frame

    def no_mesh_pass(*args: object, **kwargs: object) -> None:
        raise AssertionError("a mesh pass was built with nucleus_mesh off")

    monkeypatch.setattr(gl_frame, "NucleusPass", no_mesh_pass)
    r = GLRenderer()
    try:
        image = r.render(scene, read_geometry=False).radiance.astype(np.float64)
    finally:
        r.release()
    ifov = scene.camera.ifov_rad
    flux = float(image.sum()) * ifov * ifov
    disc = disc_irradiance_W_m2_nm(scene, nucleus_mesh(scene.comet.nucleus, 5))
    assert flux == pytest.approx(disc, rel=1e-4)


def test_reduced_rate_is_skipped_where_the_nucleus_fills_the_frame() -> None:
    """Validation Test Description: the reduced rate is used where the nucleus's exact
    zone is a small part of the image (the 10⁴ km far scene) and not where it covers most
    of it (the 67P-like nucleus from 60 km, which overfills the 5° field) or where the camera is
    inside its bounding sphere's zone (renderer.gl.coma_reduced.worth_it)."""
    from renderer.gl.coma_reduced import worth_it
    from renderer.gl.view import frame_geometry
    from renderer.nucleus import bounding_radius_km

    far = _scene("far", 256)
    assert worth_it(frame_geometry(far), bounding_radius_km(far.comet.nucleus))
    near = dataclasses.replace(_scene("close", 256),
                               pose=CameraPose.looking_at((0.0, 60.0, 0.0)))
    assert not worth_it(frame_geometry(near), bounding_radius_km(near.comet.nucleus))
