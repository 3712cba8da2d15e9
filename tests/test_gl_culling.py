"""Validates that the GL renderer culls a nucleus behind the camera as the reference does.

Reference: the float64 reference renderer (renderer.reference.render), which draws an
unresolved nucleus only when its centre is in front of the camera (n̂_z > 1e-6). Before
the fix the GL frame drew the flux-equivalent spot at the mirror point of the nucleus
direction (pixel (63.5, 63.5) with the nucleus straight behind, 5° off the centre when
175° off), ~10³ times the coma there.
Tolerance: 1e-3 of the frame's peak anywhere (the issue's bound; GL's float32 coma is
good to ~1e-6 of the peak on these geometries).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from gl_fixtures import gl_errors, gl_renderer  # noqa: F401

from renderer.coma_model import default_coma
from renderer.gl.frame import GLRenderer
from renderer.reference import render
from renderer.scene import NAVCAM, CameraPose, Comet, Effects, Nucleus, Scene, Sun

pytestmark = pytest.mark.gl

# A 24° wide camera, so that the mirror point of a nucleus 175° off (5° off the boresight)
# lies in the field.
CAM = dataclasses.replace(NAVCAM.with_size(128, 128), focal_length_mm=30.5)


def _away_scene(off_deg: float, shape: str) -> Scene:
    """The camera 3·10⁴ km from the nucleus (unresolved: 0.02 px), its boresight
    ``off_deg`` from the nucleus direction (180: straight away from it)."""
    r = np.array([3.0e4, 0.0, 0.0])
    a = np.radians(180.0 - off_deg)
    look = r + 1.0e4 * np.array([np.cos(a), np.sin(a), 0.0])
    nuc = Nucleus(shape="mesh", mesh="67p-like") if shape == "mesh" else Nucleus(radius_km=2.0)
    return Scene(
        pose=CameraPose.looking_at(tuple(r), tuple(look)),
        camera=CAM,
        sun=Sun(s_hat_N=(0.0, 1.0, 0.0)),
        comet=Comet(nucleus=nuc, coma=default_coma(1000.0)),
        effects=Effects(stars=False, coma_per_pixel=True),
    )


@pytest.mark.parametrize("off_deg", [180.0, 175.0])
@pytest.mark.parametrize("shape", ["sphere", "mesh"])
def test_nucleus_behind_camera_against_reference(
    gl_renderer: GLRenderer,  # noqa: F811 (fixture from gl_fixtures)
    off_deg: float,
    shape: str,
) -> None:
    """Validation Test Description: with the nucleus straight behind the camera and 175°
    off the boresight, the GL frame is the reference's to 1e-3 of the peak in every pixel
    (no spot at the mirror point)."""
    scene = _away_scene(off_deg, shape)
    ref = render(scene).radiance
    gl = gl_renderer.render(scene).radiance.astype(np.float64)
    peak = float(ref.max())
    assert peak > 0.0
    assert float(np.max(np.abs(gl - ref))) <= 1e-3 * peak
