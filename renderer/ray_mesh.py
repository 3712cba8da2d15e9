"""Batch first hits of rays on a triangle mesh: exact, float64, deterministic, vectorised.

One job: given a triangle mesh and n rays o + t d, return for every ray the nearest hit
t ≥ 0 and the face it hits (−1 and inf for a miss).

Why hand-written: trimesh's ``ray_triangle.RayMeshIntersector`` (the reference the tests
compare with) queries its r-tree once per ray in a Python loop (≈ 7 rtree calls per ray:
~75 % of a far-range frame went there); its Embree backend is float32 and does not resolve
ties on shared edges deterministically, while the renderer needs float64 hits that are
bit-identical run to run.

Method. The triangles' bounding boxes are binned on a uniform grid in the frame the
vertices are given in (CSR cell → triangle lists, built once), with cells ``_Z_ASPECT``
times taller along z than wide. The renderer hands the mesh over already rotated into a
frame whose z is the rays' mean direction, so nearly parallel rays (camera rays at range,
Sun rays for self-shadowing) sweep a thin column of few, tall cells. Each ray is clipped to
the mesh's (padded) bounding box and its segment cut into pieces spanning at most
``_PIECE_CELLS`` cells along every axis, so a ray far from parallel to z (a wide field near
the nucleus) costs in proportion to the cells it crosses, not to the square of that, and
never looks at the faces far above or below its path. The (piece, triangle) candidate pairs
are gathered without a per-ray Python loop (ragged ranges by ``np.repeat``/``cumsum``, one
contiguous CSR slice per grid row of a piece's box), deduplicated exactly with the
reference-cell rule (a pair is kept only in the cell holding the lower corner of the two
boxes' overlap, in integer cell indices), pruned by a box-overlap test and tested with
Möller–Trumbore (1997) in float64. Each ray keeps its smallest t ≥ 0, ties broken by the
smallest face index. Pairs are processed in chunks of about ``max_pairs`` so memory stays
bounded (a 512² frame of oblique rays included).

Cost on the shipped 67P-like mesh (20 480 faces, a loaded 2-core machine, so rough):
~2–6 µs per ray for camera bundles at 10³–10⁵ km, ~5 µs for Sun rays from the surface,
~20 µs for a ±10° bundle from 10 km, ~80 µs for rays perpendicular to the grid's z (the
worst case: linear in the ≈ 300 cells they cross); trimesh's intersector took 30–60 µs
per ray on the far bundles and 140–220 µs on the 10 km one in the same runs.

Assumptions and limitations: the barycentric test accepts points up to ``_BARY_TOL``
outside a triangle (≈ 1e-13 km for the shipped mesh), so a ray through a shared edge is
never lost in a rounding crack; it then hits both faces at the same t and the smaller face
index wins. Degenerate (zero-area) faces and rays lying in a triangle's plane never hit.
Boxes are padded by ``_PAD_REL`` of the mesh extent so rounding cannot drop a candidate.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = ["RayMeshGrid"]

_PAD_REL = 1e-9  # box padding, relative to the mesh's extent
_BARY_TOL = 1e-12  # barycentric slack: no cracks on shared edges
_PIECE_CELLS = 2  # a swept box spans at most this many cells along its long side
_Z_ASPECT = 16.0  # cell height / width: the rays run along z
_MAX_CELLS_PER_SIDE = 2048
_DEFAULT_MAX_PAIRS = 1 << 19  # candidate entries per chunk (≈ 50–100 MB of temporaries)


_F64 = NDArray[np.float64]


class _Pieces(NamedTuple):
    """Pieces of the clipped segments: each one's ray and bounding box (padded) [km]."""

    ray: NDArray[np.int64]
    lo: NDArray[np.float64]
    hi: NDArray[np.float64]


class _Nearest(NamedTuple):
    """Each ray's nearest hit so far (t, face), updated in place."""

    t: NDArray[np.float64]
    face: NDArray[np.int64]


def _ragged_arange(starts: NDArray[np.int64], counts: NDArray[np.int64]) -> NDArray[np.int64]:
    """Concatenation of arange(s, s + c) for every (s, c) pair, without a Python loop."""
    total = int(counts.sum())
    if total == 0:
        return np.zeros(0, dtype=np.int64)
    first = np.cumsum(counts) - counts
    return np.arange(total, dtype=np.int64) + np.repeat(starts - first, counts)


class RayMeshGrid:
    """A triangle mesh with a uniform grid over its faces, for batch first-hit queries.

    ``vertices`` (m, 3) float64, ``faces`` (F, 3) int indices. ``cells_per_face`` sets the
    resolution (≈ cells_per_face × F cells in an xy layer; cells are _Z_ASPECT times taller
    along z). The grid is in the vertices' own frame: rotate the mesh so that z is along
    the rays for the cheapest queries.

    >>> v = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    >>> face, t = RayMeshGrid(v, np.array([[0, 1, 2]])).first_hits(
    ...     np.array([[0.2, 0.2, 5.0]]), np.array([[0.0, 0.0, -1.0]]))
    >>> int(face[0]), float(t[0])
    (0, 5.0)
    """

    def __init__(
        self,
        vertices: NDArray[np.float64],
        faces: NDArray[np.integer],
        cells_per_face: float = 1.0,
    ) -> None:
        vertices = np.asarray(vertices, dtype=np.float64)
        faces = np.asarray(faces, dtype=np.int64)
        if vertices.ndim != 2 or vertices.shape[1] != 3:
            raise ValueError(f"vertices must have shape (m, 3), got {vertices.shape}")
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise ValueError(f"faces must have shape (F, 3) with F ≥ 1, got {faces.shape}")
        tri = vertices[faces]
        self._v0 = np.ascontiguousarray(tri[:, 0])
        self._e1 = np.ascontiguousarray(tri[:, 1] - tri[:, 0])
        self._e2 = np.ascontiguousarray(tri[:, 2] - tri[:, 0])
        lo, hi = tri.min(axis=1), tri.max(axis=1)
        extent = float(np.max(hi.max(axis=0) - lo.min(axis=0)))
        self._pad = _PAD_REL * max(extent, 1e-300)
        self._box_lo = lo.min(axis=0) - 2.0 * self._pad
        self._box_hi = hi.max(axis=0) + 2.0 * self._pad
        self._tri_lo = lo - self._pad  # padded face boxes, binned on the grid
        self._tri_hi = hi + self._pad

        # Cells of side c in x, y and _Z_ASPECT · c in z (the rays' mean direction): a ray
        # along z crosses few cells, an oblique one sees only the faces near its path.
        size = self._box_hi - self._box_lo
        cell = math.sqrt(float(size[0] * size[1]) / max(cells_per_face * len(faces), 1.0))
        cell_size = cell * np.array([1.0, 1.0, _Z_ASPECT])
        self._n = np.clip(np.ceil(size / cell_size), 1, _MAX_CELLS_PER_SIDE).astype(np.int64)
        self._inv_cell = self._n / size
        nx, ny, nz = (int(k) for k in self._n)

        # CSR: cell ((iz · ny + iy) · nx + ix) → the faces whose padded box touches it.
        ix0, iy0, iz0 = self._cell(self._tri_lo)
        ix1, iy1, iz1 = self._cell(self._tri_hi)
        self._t0 = np.stack([ix0, iy0, iz0], axis=1)
        wx, wy = ix1 - ix0 + 1, iy1 - iy0 + 1
        count = wx * wy * (iz1 - iz0 + 1)
        face_of = np.repeat(np.arange(len(faces), dtype=np.int64), count)
        local = _ragged_arange(np.zeros(len(faces), dtype=np.int64), count)
        wx_f, wy_f = wx[face_of], wy[face_of]
        rest = local // wx_f
        cell_of = ((iz0[face_of] + rest // wy_f) * ny + iy0[face_of] + rest % wy_f) * nx + (
            ix0[face_of] + local % wx_f
        )
        order = np.argsort(cell_of, kind="stable")  # within a cell: ascending face index
        self._entry_face = face_of[order]
        self._entry_cell = cell_of[order]
        self._cell_start = np.concatenate(
            [[0], np.cumsum(np.bincount(cell_of, minlength=nx * ny * nz))]
        ).astype(np.int64)

    @property
    def n_faces(self) -> int:
        """Number of triangles."""
        return len(self._v0)

    def _cell(
        self, p: NDArray[np.float64]
    ) -> tuple[NDArray[np.int64], NDArray[np.int64], NDArray[np.int64]]:
        """Grid cell indices (ix, iy, iz) of points, clipped to the grid."""
        k = np.floor((p - self._box_lo) * self._inv_cell)
        k = np.clip(k, 0, self._n - 1).astype(np.int64)
        return k[..., 0], k[..., 1], k[..., 2]

    def first_hits(
        self,
        origins: NDArray[np.float64],
        directions: NDArray[np.float64],
        max_pairs: int = _DEFAULT_MAX_PAIRS,
    ) -> tuple[NDArray[np.int64], NDArray[np.float64]]:
        """Nearest hit of each ray o + t d with t ≥ 0 (t in units of |d|).

        ``origins`` and ``directions`` (n, 3) (an origin (3,) is broadcast). Returns
        ``face`` (n,) int64, −1 for a miss, and ``t`` (n,) float64, inf for a miss.
        """
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        o = np.broadcast_to(np.asarray(origins, dtype=np.float64), d.shape)
        if max_pairs < 1:
            raise ValueError(f"max_pairs must be a positive integer, got {max_pairs}")
        n = len(d)
        best_t = np.full(n, np.inf)
        best_face = np.full(n, -1, dtype=np.int64)
        if n == 0:
            return best_face, best_t
        ray, t_a, t_b = self._clip_to_box(o, d)
        if ray.size == 0:
            return best_face, best_t
        pieces = self._pieces(o, d, ray, t_a, t_b)
        q0 = np.stack(self._cell(pieces.lo), axis=1)
        qix1, qiy1, qiz1 = self._cell(pieces.hi)
        # (piece, grid row) ranges: one contiguous CSR slice per (iz, iy) row of a box.
        nx, ny = int(self._n[0]), int(self._n[1])
        wy = qiy1 - q0[:, 1] + 1
        rows = wy * (qiz1 - q0[:, 2] + 1)
        row_piece = np.repeat(np.arange(len(pieces.ray), dtype=np.int64), rows)
        local = _ragged_arange(np.zeros(len(rows), dtype=np.int64), rows)
        wy_r = wy[row_piece]
        row = (q0[row_piece, 2] + local // wy_r) * ny + q0[row_piece, 1] + local % wy_r
        start = self._cell_start[row * nx + q0[row_piece, 0]]
        count = self._cell_start[row * nx + qix1[row_piece] + 1] - start
        # Chunks of whole rows, each starting within its own block of max_pairs entries.
        chunk_of = (np.cumsum(count) - count) // max_pairs
        edges = np.flatnonzero(np.diff(chunk_of)) + 1
        best = _Nearest(best_t, best_face)
        for sel in np.split(np.arange(len(count)), edges):
            self._chunk(o, d, pieces, q0, row_piece[sel], start[sel], count[sel], best)
        return best_face, best_t

    def _clip_to_box(
        self, o: NDArray[np.float64], d: NDArray[np.float64]
    ) -> tuple[NDArray[np.int64], NDArray[np.float64], NDArray[np.float64]]:
        """Rays that meet the padded mesh box at t ≥ 0, with their entry and exit t."""
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            t1 = (self._box_lo - o) / d
            t2 = (self._box_hi - o) / d
        inside = (o >= self._box_lo) & (o <= self._box_hi)
        # d = 0 along an axis: the slab is all of t if the origin lies in it, else empty.
        zero = d == 0.0
        t_min = np.where(zero, np.where(inside, -np.inf, np.inf), np.minimum(t1, t2))
        t_max = np.where(zero, np.where(inside, np.inf, -np.inf), np.maximum(t1, t2))
        t_a = np.maximum(t_min.max(axis=1), 0.0)
        t_b = t_max.min(axis=1)
        ray = np.flatnonzero(t_a <= t_b)
        return ray, t_a[ray], t_b[ray]

    def _pieces(
        self, o: _F64, d: _F64, ray: NDArray[np.int64], t_a: _F64, t_b: _F64
    ) -> _Pieces:
        """Cut each clipped segment into pieces whose boxes span ≤ _PIECE_CELLS cells."""
        p_a = o[ray] + t_a[:, None] * d[ray]
        p_b = o[ray] + t_b[:, None] * d[ray]
        span = np.max(np.abs(p_b - p_a) * self._inv_cell, axis=1)
        k = np.maximum(np.ceil(span / _PIECE_CELLS), 1.0).astype(np.int64)
        piece_ray = np.repeat(ray, k)
        j = _ragged_arange(np.zeros(len(ray), dtype=np.int64), k).astype(np.float64)
        kk = np.repeat(k, k).astype(np.float64)
        ta, tb = np.repeat(t_a, k), np.repeat(t_b, k)
        s0 = ta + (tb - ta) * (j / kk)
        s1 = np.where(j + 1.0 == kk, tb, ta + (tb - ta) * ((j + 1.0) / kk))
        q0 = o[piece_ray] + s0[:, None] * d[piece_ray]
        q1 = o[piece_ray] + s1[:, None] * d[piece_ray]
        return _Pieces(piece_ray, np.minimum(q0, q1) - self._pad, np.maximum(q0, q1) + self._pad)

    def _chunk(
        self,
        o: NDArray[np.float64],
        d: NDArray[np.float64],
        pieces: _Pieces,
        q0: NDArray[np.int64],
        row_piece: NDArray[np.int64],
        start: NDArray[np.int64],
        count: NDArray[np.int64],
        best: _Nearest,
    ) -> None:
        """Test one chunk of candidate pairs and merge its nearest hits into ``best``."""
        piece_ray, piece_lo, piece_hi = pieces
        best_t, best_face = best
        entry = _ragged_arange(start, count)
        piece = np.repeat(row_piece, count)
        face = self._entry_face[entry]
        # Reference-cell rule: each (piece, face) pair is kept in exactly one cell.
        c = np.maximum(q0[piece], self._t0[face])
        nx, ny = int(self._n[0]), int(self._n[1])
        keep = self._entry_cell[entry] == (c[:, 2] * ny + c[:, 1]) * nx + c[:, 0]
        keep &= np.all(self._tri_lo[face] <= piece_hi[piece], axis=1)
        keep &= np.all(self._tri_hi[face] >= piece_lo[piece], axis=1)
        piece, face = piece[keep], face[keep]
        if face.size == 0:
            return
        ray = piece_ray[piece]
        t = _moller_trumbore(o[ray], d[ray], self._v0[face], self._e1[face], self._e2[face])
        hit = np.isfinite(t)
        ray, t, face = ray[hit], t[hit], face[hit]
        if ray.size == 0:
            return
        order = np.lexsort((face, t, ray))
        ray, t, face = ray[order], t[order], face[order]
        first = np.ones(ray.size, dtype=bool)
        first[1:] = ray[1:] != ray[:-1]
        ray, t, face = ray[first], t[first], face[first]
        better = (t < best_t[ray]) | ((t == best_t[ray]) & (face < best_face[ray]))
        best_t[ray[better]] = t[better]
        best_face[ray[better]] = face[better]


def _moller_trumbore(
    o: NDArray[np.float64],
    d: NDArray[np.float64],
    v0: NDArray[np.float64],
    e1: NDArray[np.float64],
    e2: NDArray[np.float64],
) -> NDArray[np.float64]:
    """Ray parameter t of each (ray, triangle) pair's hit, inf where it misses or t < 0.

    Möller & Trumbore (1997), "Fast, minimum storage ray-triangle intersection", J. Graphics
    Tools 2(1): barycentric (u, v) and t from Cramer's rule with the edge vectors e1, e2.
    """
    p = np.cross(d, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = det != 0.0
    inv = 1.0 / np.where(ok, det, 1.0)
    s = o - v0
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = np.einsum("ij,ij->i", d, q) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    ok &= (u >= -_BARY_TOL) & (v >= -_BARY_TOL) & (u + v <= 1.0 + _BARY_TOL) & (t >= 0.0)
    return np.where(ok, t, np.inf)
