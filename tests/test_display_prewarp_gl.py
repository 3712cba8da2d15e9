"""The pre-warp on the GPU (renderer/gl/prewarp_pass.py) against exact bilinear resampling.

Outside reference: ``scipy.ndimage.map_coordinates`` (order 1, constant 0 outside), the
textbook bilinear interpolation in float64 — the operation the pass and ``cv2.remap`` both
claim to do. GL runs on Mesa llvmpipe through EGL (tests/gl_fixtures.py), so it runs here.
"""

from __future__ import annotations

import math

import moderngl
import numpy as np
from gl_fixtures import gl_ctx, gl_errors  # noqa: F401
from scipy import ndimage

from harness.display.geometry import CollimatorGeometry, prewarp_maps, remap_radiance
from renderer.gl.prewarp_pass import PrewarpPass
from renderer.scene import NAVCAM

ARCSEC = math.pi / (180 * 3600)


def _case(n: int = 192) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray]]:
    cam = NAVCAM.with_size(n, n)
    g = CollimatorGeometry(
        focal_px=1.003 / cam.ifov_rad,
        cu_px=(n - 1) / 2 + 1.7,
        cv_px=(n - 1) / 2 - 2.2,
        rotvec_rad=(40 * ARCSEC, -30 * ARCSEC, 900 * ARCSEC),
        distortion=(1.5, 0.0, 0.003, -0.002, 0.0),
    )
    rng = np.random.default_rng(7)
    image = rng.random((n, n)).astype(np.float32)  # worst case for interpolation: white noise
    return image, prewarp_maps(g, cam.K, n, n)


def test_gl_prewarp_against_scipy_bilinear_map_coordinates(gl_ctx: moderngl.Context) -> None:  # noqa: F811
    """Validation Test Description: the GL pass resamples a white-noise frame through a
    distorted, rotated, decentred pre-warp map as float64 bilinear interpolation does
    (``map_coordinates`` order 1, 0 beyond the edge: "grid-constant") to 2e-6 of the
    frame's range (float32 weights and positions), including the pixels the map sends
    outside the source; texture → texture (``run``) gives the same numbers."""
    image, maps = _case()
    ref = ndimage.map_coordinates(
        image.astype(np.float64), [maps[1], maps[0]], order=1, mode="grid-constant", cval=0.0
    )
    pw = PrewarpPass(gl_ctx, *maps, (image.shape[1], image.shape[0]))
    src = gl_ctx.texture((image.shape[1], image.shape[0]), 1, image.tobytes(), dtype="f4")
    try:
        got = pw.warp_array(image)
        # the GPU-resident path: texture in, texture out, the same numbers
        on_gpu = np.frombuffer(pw.run(src).read(), np.float32).reshape(image.shape)
    finally:
        src.release()
        pw.release()
    np.testing.assert_array_equal(on_gpu, got)
    outside = (maps[0] < 0) | (maps[1] < 0)
    assert outside.any()  # the case exercises the border
    np.testing.assert_allclose(got, ref, rtol=0, atol=2e-6)


def test_cpu_prewarp_against_scipy_bilinear_map_coordinates() -> None:
    """Validation Test Description: the CPU pre-warp (``cv2.remap``, bilinear, 0 beyond the
    edge) matches float64 bilinear interpolation to 1e-6 of the range (OpenCV 5 interpolates
    float32 frames through float maps without OpenCV 4's 1/32 px weight table, whose error
    would be up to 1/64 of the range here: the bound would catch its return)."""
    image, maps = _case()
    ref = ndimage.map_coordinates(
        image.astype(np.float64), [maps[1], maps[0]], order=1, mode="grid-constant", cval=0.0
    )
    np.testing.assert_allclose(remap_radiance(image, maps), ref, rtol=0, atol=1e-6)
