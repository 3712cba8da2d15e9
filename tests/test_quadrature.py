"""Validates renderer.quadrature: the numeric line-of-sight quadrature of the coma.

Reference: the closed form (renderer.coma, itself validated against mpmath and scipy in
test_coma.py and test_coma_integral.py). The quadrature must converge to it: ≤ 1e-9 at
128 nodes per segment over a 1000 km frame's rays, monotonically better with more nodes.
"""

from __future__ import annotations

import numpy as np
import pytest

from renderer.coma import coma_i_over_f
from renderer.coma_model import default_coma
from renderer.quadrature import quadrature_i_over_f
from renderer.reference import camera_rays_N
from renderer.scene import CameraIntrinsics, CameraPose, Coma, Scene, Sun


@pytest.fixture(scope="module")
def rays() -> tuple[Scene, np.ndarray]:
    scene = Scene(
        pose=CameraPose.looking_at((300.0, 900.0, 100.0)),
        camera=CameraIntrinsics().with_size(64, 64),
    )
    return scene, camera_rays_N(scene)


def test_quadrature_converges_to_the_closed_form(rays) -> None:
    """Validation Test Description: the median and max relative error against the closed
    form fall with the node count and are ≤ 1e-9 at 128 nodes, on every ray of a 64² frame
    at 1000 km, shadow on, R_max = 5000 km."""
    scene, d = rays
    coma = Coma(bins=default_coma().bins, R_max_km=5000.0)
    sun = Sun(s_hat_N=(0.0, 0.6, 0.8))
    exact = coma_i_over_f(coma, sun, scene.pose.r_C, d, 2.0, shadow=True)
    errs = []
    for n in (8, 32, 128):
        q = quadrature_i_over_f(coma, sun, scene.pose.r_C, d, 2.0, n_samples=n, shadow=True)
        errs.append(float(np.max(np.abs(q / exact - 1))))
    assert errs[0] > errs[1] > errs[2]
    assert errs[2] <= 1e-9


def test_bad_sample_count_is_refused(rays) -> None:
    """Validation Test Description: n_samples < 1 raises ValueError naming the value."""
    scene, d = rays
    with pytest.raises(ValueError, match="n_samples must be ≥ 1, got 0"):
        quadrature_i_over_f(default_coma(), Sun(), scene.pose.r_C, d, 2.0, n_samples=0)
