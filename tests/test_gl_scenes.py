"""Validates the GL renderer against the float64 reference on the shipped scenes.

Reference: renderer.reference.render (float64, closed-form coma per pixel, ray-traced
nucleus). Tolerances: the issue's bounds — at 1024², ≤ 1e-4 at the 99.9th percentile of
the per-pixel relative error and ≤ 1e-3 in the frame's total flux; with a mesh and the
nucleus's light off, ≤ 1e-3 of the peak anywhere.

The nucleus's own light at its silhouette: the reference supersamples silhouette pixels
(and sharp-terminator and cast-shadow-edge pixels, renderer.nucleus.edge_pixels) with
ss × ss rays on a regular sub-pixel grid; the GL nucleus pass picks the same pixels from its
pixel-centre samples and draws them again on the same grid (renderer/gl/nucleus_pass.py).
Both the light-on and the light-off frames are compared: light off isolates the coma, its
stop at the mesh surface and the stars' occlusion; light on adds the nucleus's radiance
(before the supersampling: mid −4.2e-3 in total flux, close +2.2e-3, inside 5.2e-4 at the
99.9th percentile, single limb pixels up to 13 %).
"""

from __future__ import annotations

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from gl_fixtures import gl_errors, gl_renderer  # noqa: F401

from renderer.gl.frame import GLRenderer
from renderer.reference import render
from renderer.scene import Scene
from renderer.scene_yaml import load_scene

pytestmark = pytest.mark.gl
SCENES = Path(__file__).resolve().parents[1] / "campaigns" / "scenes"


def _scene(name: str, size: int, **effects: bool) -> Scene:
    sc = load_scene(SCENES / f"{name}.yaml")
    fx = dataclasses.replace(sc.effects, coma_per_pixel=True, stars=False, **effects)
    return dataclasses.replace(sc, camera=sc.camera.with_size(size, size), effects=fx)


def test_mesh_rays_end_at_the_surface_with_the_nucleus_off(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
) -> None:
    """Validation Test Description: the close scene (67P-like mesh, 10³ km) at 256² with
    ``effects.nucleus: false``: both backends end the coma's rays at the mesh
    (Nucleus.rays_end_at_surface), so they agree to 1e-3 of the peak in every pixel (the
    reference used to end them at the volume-equivalent sphere: 74 pixels up to 59 %)."""
    sc = _scene("close", 256, nucleus=False)
    ref = render(sc).radiance
    gl = gl_renderer.render(sc).radiance.astype(np.float64)
    assert float(np.max(np.abs(gl - ref))) <= 1e-3 * float(ref.max())


@pytest.mark.slow
@pytest.mark.parametrize("name", ["far", "mid", "close", "inside"])
def test_shipped_scenes_at_1024_against_reference(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    name: str,
) -> None:
    """Validation Test Description: each shipped scene at 1024² (nucleus light off, see
    the module docstring): the 99.9th percentile of |GL − ref|/ref over pixels above 1e-6
    of the peak is ≤ 1e-4 and the total flux agrees to 1e-3."""
    _assert_agree(gl_renderer, _scene(name, 1024, nucleus=False))


@pytest.mark.slow
@pytest.mark.parametrize("name", ["far", "mid", "close", "inside"])
def test_shipped_scenes_at_1024_with_the_nucleus_light(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    name: str,
) -> None:
    """Validation Test Description: each shipped scene at 1024² as shipped (the nucleus's
    own light on, stars off): the 99.9th percentile of |GL − ref|/ref over pixels above
    1e-6 of the peak is ≤ 1e-4 and the total flux agrees to 1e-3 — GL's silhouette pixels
    are the reference's ss × ss means (measured: ≤ 5.1e-5 and ≤ 4.2e-4; GL at pixel
    centres gave 5.2e-4 and 4.2e-3)."""
    _assert_agree(gl_renderer, _scene(name, 1024))


def _assert_agree(gl_renderer: GLRenderer, sc: Scene) -> None:  # noqa: F811
    ref = render(sc).radiance
    gl = gl_renderer.render(sc).radiance.astype(np.float64)
    lit = ref > 1e-6 * float(ref.max())
    rel = np.abs(gl - ref)[lit] / ref[lit]
    assert float(np.percentile(rel, 99.9)) <= 1e-4
    assert abs(float(gl.sum()) / float(ref.sum()) - 1.0) <= 1e-3
