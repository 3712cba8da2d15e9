"""The image cut into the regions covered by each set of jet footprints, as triangles.

llvmpipe runs every instruction of a fragment shader on every pixel it draws (an ``if``
only masks lanes), so a pixel pays for each jet its shader carries. The coma pass
therefore draws, per set S of cones, a variant carrying exactly S over the pixels whose
footprints (:mod:`renderer.gl.jet_footprint`) are S — most of the image with none.

The regions come from a sweep: the footprints, clipped to the image, are convex; between
consecutive event heights (every vertex and every crossing of two polygons' edges) each
polygon's left and right sides are single straight segments in a fixed left-to-right
order, so each band splits into trapezoids, each inside a fixed set of polygons.
Neighbouring trapezoids share their sides exactly (the same float64 end points) and
bands meet on exactly horizontal lines, so the triangles tile the image with no gap and
no overlap under GL's rasterisation rules (shared edges, top-left rule): every pixel is
shaded exactly once.

Assumptions and limitations: convex polygons in pixel coordinates (centres at integers;
the image is [−½, w − ½] × [−½, h − ½]).
"""

from __future__ import annotations

import itertools

import numpy as np
from numpy.typing import NDArray

__all__ = ["clip_to_image", "regions"]

F64 = NDArray[np.float64]


def clip_to_image(poly: F64, width: int, height: int) -> F64:
    """Sutherland–Hodgman clip of a convex polygon (n, 2) to the image rectangle."""
    pts = [(float(x), float(y)) for x, y in np.asarray(poly, dtype=np.float64)]
    for axis, bound, keep_below in ((0, -0.5, False), (0, width - 0.5, True),
                                    (1, -0.5, False), (1, height - 0.5, True)):
        res: list[tuple[float, float]] = []
        for i, p in enumerate(pts):
            q = pts[(i + 1) % len(pts)]
            p_in = p[axis] <= bound if keep_below else p[axis] >= bound
            q_in = q[axis] <= bound if keep_below else q[axis] >= bound
            if p_in:
                res.append(p)
            if p_in != q_in:
                t = (bound - p[axis]) / (q[axis] - p[axis])
                other = p[1 - axis] + t * (q[1 - axis] - p[1 - axis])
                res.append((bound, other) if axis == 0 else (other, bound))
        pts = res
        if not pts:
            break
    return np.array(pts, dtype=np.float64).reshape(-1, 2)


def _sides(poly: list[tuple[float, float]]) -> tuple[list, list]:
    """A convex polygon's left and right sides as edges (a, b) with a_y < b_y."""
    n = len(poly)
    ccw = sum(poly[i][0] * poly[(i + 1) % n][1] - poly[(i + 1) % n][0] * poly[i][1]
              for i in range(n)) > 0.0
    left, right = [], []
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        if p[1] == q[1]:
            continue  # horizontal: no side within a band
        up = q[1] > p[1]
        # Counter-clockwise (x right, y up), the interior is left of p → q: an edge going
        # up bounds the polygon on its right.
        (right if up == ccw else left).append((p, q) if up else (q, p))
    return left, right


def _x_on(a: tuple[float, float], b: tuple[float, float], y: float) -> float:
    """x of edge a → b at height y, its end points exactly at theirs."""
    if y == a[1]:
        return float(a[0])
    if y == b[1]:
        return float(b[0])
    return float(a[0] + (y - a[1]) / (b[1] - a[1]) * (b[0] - a[0]))


def _side_at(edges: list, ya: float, yb: float) -> tuple[float, float, float]:
    """x of the side spanning the band [ya, yb] at its top, bottom and middle."""
    ym = 0.5 * (ya + yb)
    for a, b in edges:
        if a[1] <= ym <= b[1]:
            return _x_on(a, b, ya), _x_on(a, b, yb), _x_on(a, b, ym)
    raise ValueError("band outside the polygon's span")


def _crossings(polys: list[F64]) -> F64:
    """Heights where edges of two different polygons cross (vectorised per pair)."""
    ys = [np.empty(0)]
    for pa, pb in itertools.combinations(polys, 2):
        p, r = pa[:, None, :], (np.roll(pa, -1, axis=0) - pa)[:, None, :]
        q, s = pb[None, :, :], (np.roll(pb, -1, axis=0) - pb)[None, :, :]
        den = r[..., 0] * s[..., 1] - r[..., 1] * s[..., 0]
        qp = q - p
        with np.errstate(divide="ignore", invalid="ignore"):
            t = (qp[..., 0] * s[..., 1] - qp[..., 1] * s[..., 0]) / den
            u = (qp[..., 0] * r[..., 1] - qp[..., 1] * r[..., 0]) / den
        hit = (den != 0.0) & (t >= 0.0) & (t <= 1.0) & (u >= 0.0) & (u <= 1.0)
        t = np.where(hit, t, 0.0)
        ys.append((p[..., 1] + t * r[..., 1])[hit])
    return np.concatenate(ys)


def regions(polys: list[F64], width: int, height: int) -> dict[tuple[int, ...], F64]:
    """Triangles (3n, 2) [px] per set of polygon indices (sorted tuple; () for none) that
    tile the image: a pixel's centre lies in the triangles of the set of polygons that
    hold it (up to the polygons' edges themselves, which the footprints' margin covers)."""
    y0, y1 = -0.5, height - 0.5
    x0, x1 = -0.5, width - 0.5
    clipped = [(k, clip_to_image(p, width, height)) for k, p in enumerate(polys)]
    clipped = [(k, p) for k, p in clipped if len(p) >= 3]
    ys = {y0, y1}
    for _, p in clipped:
        ys.update(float(v) for v in p[:, 1])
    ys.update(float(y) for y in _crossings([p for _, p in clipped]) if y0 < y < y1)
    levels = sorted(ys)
    # Plain floats from here: a frame sweeps a few dozen bands, numpy per item costs more.
    sides = [(k, float(p[:, 1].min()), float(p[:, 1].max()),
              *_sides([(float(x), float(y)) for x, y in p])) for k, p in clipped]
    tris: dict[tuple[int, ...], list[float]] = {}
    for ya, yb in zip(levels[:-1], levels[1:], strict=True):
        if yb <= ya:
            continue
        # Every boundary line of the band: (x at top, x at bottom, x at the middle, polygon,
        # +1 entering / -1 leaving left to right).
        lines = [(x0, x0, x0, -1, 0), (x1, x1, x1, -1, 0)]
        for k, pmin, pmax, left, right in sides:
            if not (pmin <= ya and yb <= pmax):
                continue
            for chain, sign in ((left, 1), (right, -1)):
                lines.append((*_side_at(chain, ya, yb), k, sign))
        lines.sort(key=lambda ln: (ln[2], -ln[4]))
        inside: set[int] = set()
        for left_ln, right_ln in zip(lines[:-1], lines[1:], strict=True):
            if left_ln[3] >= 0:
                (inside.add if left_ln[4] > 0 else inside.discard)(left_ln[3])
            key = tuple(sorted(inside))
            xa, xb, xc, xd = left_ln[0], right_ln[0], right_ln[1], left_ln[1]
            if xa == xb and xc == xd:
                continue  # no width: nothing to draw
            # (a, b, c) and (a, c, d) of the trapezoid a b (top) c d (bottom)
            tris.setdefault(key, []).extend(
                (xa, ya, xb, ya, xc, yb, xa, ya, xc, yb, xd, yb))
    return {k: np.array(v, dtype=np.float64).reshape(-1, 2) for k, v in tris.items()}
