"""A smooth image from few samples: bilinear interpolation on a quadtree refined until a
measured interpolation error is within a tolerance.

The image is sampled at pixel centres on a grid of ``top_step`` px (the grid is extended past
the image's last row and column to a multiple of the step; the caller evaluates those
virtual pixels too). Each square cell is then tested: its five midpoints (the four edge
centres and the centre) are evaluated exactly and compared with the bilinear interpolation
of its four corners. A cell whose error there is within ``tol`` is *accepted* and filled by
bilinear interpolation of its 3 × 3 samples (half its step); any other cell — and every cell
that touches an ``exact`` pixel — is split in four, down to cells of 2 px, whose 3 × 3
samples are all pixels (exact).

Why the test bounds the error: for a field that is quadratic over the cell the bilinear
error is −½ f_xx x(h−x) − ½ f_yy y(h−y) (the mixed term is interpolated exactly), so its
largest magnitude is at the centre or an edge centre — the five points measured — and the
accepted cell, interpolated at half the step, has a quarter of it: ≤ tol/4, a margin of
4 for the cubic and higher terms of a field that is smooth over the cell. Kinks
(silhouettes, shadow edges, a coma's outer limb) break that, so the caller marks them
``exact``.

No library does this on a pixel grid with a vectorised per-level test (scipy's
interpolators take the samples as given; python-adaptive samples point by point), hence it
is written here.

Assumptions and limitations: ``evaluate`` is deterministic (a point evaluated twice gives
the same value); the error test is a posteriori and asymptotic, not a proof — the callers'
ablation tests measure the real error against the per-pixel image.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["RefinedImage", "grid_extent", "refine_bilinear"]

F64 = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RefinedImage:
    image: F64  # (h, w) interpolated where accepted, exact elsewhere
    n_evaluated: int  # points evaluated exactly (virtual pixels included)
    exact_fraction: float  # fraction of the image's pixels whose value is exact (not filled)


def grid_extent(n_px: int, top_step: int) -> int:
    """Points along one axis of the extended grid: a multiple of ``top_step`` plus one that
    covers pixel centres 0 … n_px − 1."""
    return top_step * max(1, -(-(n_px - 1) // top_step)) + 1


def _pools(mask: NDArray[np.bool_], top_step: int) -> dict[int, NDArray[np.bool_]]:
    """Per cell size s (2 … top_step), per cell (rows, cols of cells): whether any of its
    (s + 1)² points — its far edges included — is set in ``mask`` (the extended grid).
    A closed cell is the union of its four closed children, so each size pools the last."""
    ny, nx = (mask.shape[0] - 1) // 2, (mask.shape[1] - 1) // 2
    m = mask.astype(bool)
    # closed 2-px cells: OR over the 3 × 3 points with corners at even indices
    rows = m[:-1:2] | m[1::2] | m[2::2]
    two = rows[:, :-1:2] | rows[:, 1::2] | rows[:, 2::2]
    out = {2: two[:ny, :nx]}
    size = 2
    while size < top_step:
        prev = out[size]
        out[size * 2] = prev[0::2, 0::2] | prev[1::2, 0::2] | prev[0::2, 1::2] | prev[1::2, 1::2]
        size *= 2
    return out


def refine_bilinear(
    evaluate: Callable[[NDArray[np.int64]], F64],
    shape: tuple[int, int],
    tol: float,
    exact: NDArray[np.bool_],
    top_step: int = 32,
) -> RefinedImage:
    """The image of ``shape`` (h, w) from ``evaluate`` (flat indices into the extended grid
    (grid_extent(h), grid_extent(w)), row-major → values), refined as the module says.

    ``exact`` (extended-grid shape) marks points whose cells must not be interpolated.
    ``top_step`` is a power of two ≥ 2.
    """
    if top_step < 2 or top_step & (top_step - 1):
        raise ValueError(f"top_step must be a power of two ≥ 2, got {top_step}")
    if not (tol >= 0.0):
        raise ValueError(f"tol must be non-negative, got {tol}")
    h, w = shape
    ny_e, nx_e = grid_extent(h, top_step), grid_extent(w, top_step)
    if exact.shape != (ny_e, nx_e):
        raise ValueError(f"exact must have the extended grid's shape {(ny_e, nx_e)}, "
                         f"got {exact.shape}")
    known = np.full((ny_e, nx_e), np.nan)
    flat_known = known.ravel()
    wanted = np.zeros(ny_e * nx_e, dtype=bool)
    n_eval = 0

    def fetch(rows: NDArray[np.int64], cols: NDArray[np.int64]) -> None:
        nonlocal n_eval
        flat = rows * nx_e + cols
        wanted[flat[np.isnan(flat_known[flat])]] = True  # a mark per point: no duplicates
        todo = np.flatnonzero(wanted)
        if todo.size:
            flat_known[todo] = evaluate(todo)
            wanted[todo] = False
            n_eval += todo.size

    pools = _pools(exact, top_step)
    r0 = np.arange(0, ny_e, top_step)
    c0 = np.arange(0, nx_e, top_step)
    rr, cc = np.meshgrid(r0, c0, indexing="ij")
    fetch(rr.ravel(), cc.ravel())
    filled = np.zeros((ny_e, nx_e), dtype=bool)
    image = known  # accepted cells are written over their (unknown) interior
    patches: list[tuple[int, NDArray[np.int64], NDArray[np.int64]]] = []
    # active cells: (row, col) of their top-left corner, at the current size
    cy, cx = (a.ravel() for a in np.meshgrid(r0[:-1], c0[:-1], indexing="ij"))
    size = top_step
    while cy.size and size >= 2:
        half = size // 2
        mid_r = np.concatenate([cy, cy + half, cy + half, cy + half, cy + size])
        mid_c = np.concatenate([cx + half, cx, cx + half, cx + size, cx + half])
        fetch(mid_r, mid_c)
        if size == 2:
            break  # every point of these cells is now exact
        a, b = known[cy, cx], known[cy, cx + size]
        c, d = known[cy + size, cx], known[cy + size, cx + size]
        err = np.maximum.reduce([
            np.abs(known[cy, cx + half] - 0.5 * (a + b)),
            np.abs(known[cy + half, cx] - 0.5 * (a + c)),
            np.abs(known[cy + half, cx + half] - 0.25 * (a + b + c + d)),
            np.abs(known[cy + half, cx + size] - 0.5 * (b + d)),
            np.abs(known[cy + size, cx + half] - 0.5 * (c + d)),
        ])
        accept = (err <= tol) & ~pools[size][cy // size, cx // size]
        if accept.any():
            patches.append((size, cy[accept], cx[accept]))
        ry, rx = cy[~accept], cx[~accept]
        cy = np.concatenate([ry, ry, ry + half, ry + half])
        cx = np.concatenate([rx, rx + half, rx, rx + half])
        size = half
    # Fill after refining: a patch's samples are final once its cell is accepted, but
    # writing earlier would put interpolated values where a later level reads samples.
    for size, py, px in patches:
        _fill(image, filled, size, py, px)
    view = image[:h, :w]
    return RefinedImage(
        image=np.ascontiguousarray(view),
        n_evaluated=n_eval,
        exact_fraction=1.0 - float(np.count_nonzero(filled[:h, :w])) / (h * w),
    )


def _fill(
    image: F64, filled: NDArray[np.bool_], size: int, y0: NDArray[np.int64],
    x0: NDArray[np.int64],
) -> None:
    """Bilinear interpolation of accepted cells (corners ``y0``, ``x0``) from their 3 × 3
    samples at half the cell's step, over the cell's closed square."""
    half = size // 2
    k = np.arange(3) * half
    g = image[(y0[:, None] + k)[:, :, None], (x0[:, None] + k)[:, None, :]]  # (n, 3, 3)
    # piecewise-linear weights of the size + 1 points on the 3 samples
    t = np.arange(size + 1) / half
    wgt = np.clip(1.0 - np.abs(t[:, None] - np.arange(3)[None, :]), 0.0, None)
    patch = np.matmul(np.matmul(wgt, g), wgt.T)
    o = np.arange(size + 1)
    rows = (y0[:, None] + o)[:, :, None]
    cols = (x0[:, None] + o)[:, None, :]
    image[rows, cols] = patch
    filled[rows, cols] = True
