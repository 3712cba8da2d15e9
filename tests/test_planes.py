"""Validates renderer.planes (the seed paper's planes baseline) against the closed form.

Reference: renderer.coma_integral.column_integrals along each pixel ray over the planes'
axial span x ∈ [−10⁴, 10⁴] km (float64) times the phase function. Where the texels
resolve the column (300 km < ρ < 3000 km, texel 39 km) the planes agree to 1 %; near the
nucleus they do not, which is the method's known error (benchmarks/accuracy_vs_time.py).
"""

from __future__ import annotations

import numpy as np
import pytest
from gl_fixtures import gl_ctx, gl_errors  # noqa: F401

from renderer.coma_integral import column_integrals
from renderer.coma_model import default_coma
from renderer.gl.view import frame_geometry
from renderer.phase import phase_function
from renderer.planes import AXIAL_HALF_KM, PlanesRenderer
from renderer.ray_segments import ray_geometry
from renderer.scene import NAVCAM, CameraPose, Comet, Effects, Scene, Sun

pytestmark = pytest.mark.gl


def test_planes_against_slab_limited_closed_form(gl_ctx) -> None:  # noqa: F811 (fixture from gl_fixtures)
    """Validation Test Description: 16 baked planes (256² textures) reproduce the float64
    column over the planes' ±10⁴ km axial span to 1 % for rays 300–3000 km from the
    nucleus, and err by more than 1 % (median) within 20 nucleus radii at 8.3·10⁴ km."""
    cam = NAVCAM.with_size(256, 256)
    scene = Scene(pose=CameraPose.looking_at((8.3e4, 0.0, 0.0)), camera=cam,
                  comet=Comet(coma=default_coma()), sun=Sun(s_hat_N=(0.6, 0.8, 0.0)),
                  effects=Effects(nucleus=False))
    pr = PlanesRenderer(gl_ctx)
    pr.bake(scene, 16, 256)
    img = pr.render(scene).astype(np.float64).ravel()
    pr.release()
    d_N = cam.ray_directions_C().reshape(-1, 3) @ scene.pose.dcm_CN
    g = ray_geometry(scene.pose.r_C, d_N, scene.sun.s_hat)
    # x measured from closest approach; the slab span is ±1e4 km about the nucleus plane.
    i0, i1, i2 = column_integrals(g.b, np.full_like(g.b, -AXIAL_HALF_KM),
                                  np.full_like(g.b, AXIAL_HALF_KM), g.gamma, g.delta)
    w = frame_geometry(scene).weights
    alpha = np.arccos(np.clip(-(d_N @ scene.sun.s_hat), -1, 1))
    ref = phase_function(scene.comet.coma.phase, alpha) * (w[0] * i0 + w[1] * i1 + w[2] * i2)
    mid = (g.b > 300) & (g.b < 3000)
    assert mid.sum() > 1000
    np.testing.assert_allclose(img[mid], ref[mid], rtol=1e-2)
    near = g.b < 40
    assert near.sum() >= 2
    assert np.median(np.abs(img[near] / ref[near] - 1)) > 1e-2
