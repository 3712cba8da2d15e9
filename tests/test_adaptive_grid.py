"""renderer.adaptive_grid: quadtree bilinear refinement of a smooth image.

Validates: the interpolation error against the sampled function itself (the reference:
every pixel evaluated) stays within the tolerance for the 1/ρ field the coma has away from
the nucleus; points marked exact are the function's own values; a bilinear field is
reproduced to rounding from its top grid alone; a zero tolerance evaluates every pixel;
sizes that are not a multiple of the step; bad arguments are refused by name.
"""

from __future__ import annotations

import numpy as np
import pytest

from renderer.adaptive_grid import grid_extent, refine_bilinear


def _field(h: int, w: int, fn):
    ny, nx = grid_extent(h, 32), grid_extent(w, 32)
    y, x = np.mgrid[0:ny, 0:nx].astype(np.float64)
    f = fn(x, y)
    return f, (lambda idx: f.ravel()[idx]), (ny, nx)


@pytest.mark.parametrize("shape", [(512, 512), (100, 77), (33, 257)])
@pytest.mark.parametrize("tol", [0.5, 0.05, 0.005])
def test_inverse_distance_field_within_tolerance(shape, tol) -> None:
    h, w = shape
    cx, cy = 0.37 * w + 0.3, 0.61 * h + 0.7
    f, ev, ext = _field(h, w, lambda x, y: 2000.0 / np.hypot(x - cx, y - cy))
    exact = np.hypot(*np.mgrid[0:ext[0], 0:ext[1]][::-1] - np.array([cx, cy])[:, None, None]) < 4
    out = refine_bilinear(ev, shape, tol, exact)
    err = np.abs(out.image - f[:h, :w])
    assert np.all(np.isfinite(out.image))
    assert err.max() <= tol  # the test's factor 4 of margin leaves it at ≈ tol/4
    assert np.array_equal(out.image[exact[:h, :w]], f[:h, :w][exact[:h, :w]])
    if shape == (512, 512) and tol == 0.05:
        assert out.n_evaluated < 0.1 * h * w  # the point of the exercise


def test_bilinear_field_needs_only_the_top_grid() -> None:
    h, w = 256, 256
    f, ev, ext = _field(h, w, lambda x, y: 3.0 + 0.25 * x - 0.5 * y + 1e-3 * x * y)
    out = refine_bilinear(ev, (h, w), 1e-9, np.zeros(ext, dtype=bool))
    np.testing.assert_allclose(out.image, f[:h, :w], rtol=0, atol=1e-9)
    top = (ext[0] - 1) // 32 + 1
    assert out.n_evaluated == top * top + 5 * 8 * 8 - 2 * 8 * 7  # top grid + the 1st tests


def test_zero_tolerance_is_every_pixel() -> None:
    h, w = 64, 48
    f, ev, ext = _field(h, w, lambda x, y: np.sin(x / 7.0) * np.cos(y / 5.0))
    out = refine_bilinear(ev, (h, w), 0.0, np.zeros(ext, dtype=bool))
    assert np.array_equal(out.image, f[:h, :w])
    assert out.exact_fraction == 1.0


def test_bad_arguments_are_named() -> None:
    ev = lambda idx: np.zeros(idx.size)  # noqa: E731
    with pytest.raises(ValueError, match="top_step"):
        refine_bilinear(ev, (8, 8), 0.1, np.zeros((9, 9), dtype=bool), top_step=6)
    with pytest.raises(ValueError, match="tol"):
        refine_bilinear(ev, (8, 8), -1.0, np.zeros((33, 33), dtype=bool))
    with pytest.raises(ValueError, match="extended grid"):
        refine_bilinear(ev, (8, 8), 0.1, np.zeros((8, 8), dtype=bool))
