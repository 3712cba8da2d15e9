"""Where a jet's cone can show on the image: a conservative pixel polygon per cone.

The coma pass adds each jet only over its cone's footprint (:mod:`renderer.gl.coma_pass`),
so the rays that miss every cone — most of a frame — pay nothing for the jets.

The cone K = {n + t v : t ≥ 0, v·â ≥ |v| cos θ} has its apex at the nucleus n (camera
frame C, n_z > 0). A visible point n + t v (z > 0) projects, in normalised image
coordinates p = (x/z, y/z), to

    p = p₀ + σ · M v,   p₀ = (n_x, n_y)/n_z,   M = [[1, 0, −p₀ₓ], [0, 1, −p₀ᵧ]],   σ ≥ 0

(the image of a generator is a half-line or segment from p₀ along M v). So the cone's
image lies in p₀ + cone(M K_dir), and M maps the solid cone of directions onto the cone
over the filled ellipse E = {c M â + s M (ρ cos φ ê₁ + ρ sin φ ê₂) : ρ ≤ 1} (c, s = cos θ,
sin θ; ê₁, ê₂ ⟂ â). If E holds the origin (the camera inside the cone, or looking down
its axis from behind the nucleus) that cone is the whole plane; otherwise it is the
sector between the two tangents from the origin to E's rim w(φ) = m + A cos φ + B sin φ,
where w × w′ = 0: P sin φ + Q cos φ + R = 0 with P = A × m, Q = m × B, R = A × B.

The pixel polygon is that sector (diag(f) maps it to pixels, keeping it a sector), cut
to a fan reaching past the image, widened by ``MARGIN_PX`` in every direction (the hull
of the fan's vertices moved by ±margin on both axes contains the fan's Minkowski sum with
that square): float32 rasterisation and the float32 apex cannot drop a pixel whose ray
touches the cone. Where the geometry is degenerate (nucleus not in front, E's rim through
or around the origin within a relative 1e-9) the footprint is the whole image.

Assumptions and limitations: the pinhole model of the coma pass's rays (ray_uv1); the
sector ignores R_max and the nucleus (a superset: correct, not tight).
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from renderer.gl.view import FrameGeometry

__all__ = ["MARGIN_PX", "cone_footprint_px", "full_image_px"]

F64 = NDArray[np.float64]
MARGIN_PX = 2.0
_FAN_STEPS = 8  # ≤ 22.5° per step: the fan's chords stay within cos(11.25°) of its radius
_DEGENERATE = 1e-9


def full_image_px(width: int, height: int) -> F64:
    """The whole image as a polygon (4, 2) [px], margin included."""
    m = MARGIN_PX
    return np.array([[-m - 0.5, -m - 0.5], [width - 0.5 + m, -m - 0.5],
                     [width - 0.5 + m, height - 0.5 + m], [-m - 0.5, height - 0.5 + m]])


def _perp_basis(a: tuple[float, float, float]) -> tuple[tuple[float, ...], tuple[float, ...]]:
    """Two unit vectors completing the unit ``a`` to an orthonormal frame."""
    ax, ay, az = a
    # a × x̂ or a × ŷ, whichever is far from zero
    e = (0.0, az, -ay) if abs(ax) < 0.9 else (-az, 0.0, ax)
    n = math.sqrt(e[0] * e[0] + e[1] * e[1] + e[2] * e[2])
    e1 = (e[0] / n, e[1] / n, e[2] / n)
    e2 = (ay * e1[2] - az * e1[1], az * e1[0] - ax * e1[2], ax * e1[1] - ay * e1[0])
    return e1, e2


def _cross2(u: tuple[float, float], v: tuple[float, float]) -> float:
    return u[0] * v[1] - u[1] * v[0]


def _sector(m: tuple[float, float], A: tuple[float, float],
            B: tuple[float, float]) -> tuple[float, float] | None:
    """(start angle, sweep) [rad] of the cone over the filled ellipse m + A cos + B sin,
    or None where that cone is (or may be) the whole plane."""
    P, Q, R = _cross2(A, m), _cross2(m, B), _cross2(A, B)
    rho = math.hypot(P, Q)
    scale = (math.hypot(*m) + math.hypot(*A) + math.hypot(*B)) ** 2
    if not rho > abs(R) + _DEGENERATE * scale:
        return None  # the origin on or inside the ellipse (or a degenerate ellipse)
    phi0 = math.atan2(P, Q)
    dphi = math.acos(max(-1.0, min(1.0, -R / rho)))
    ends = []
    for phi in (phi0 - dphi, phi0 + dphi):
        cp, sp = math.cos(phi), math.sin(phi)
        ends.append(math.atan2(m[1] + A[1] * cp + B[1] * sp, m[0] + A[0] * cp + B[0] * sp))
    mid = math.atan2(m[1], m[0])
    # The sector is the arc between the two tangent directions that holds the centre m.
    lo, hi = ends
    sweep = (hi - lo) % (2.0 * math.pi)
    if (mid - lo) % (2.0 * math.pi) > sweep:
        lo, sweep = hi, 2.0 * math.pi - sweep
    if sweep >= math.pi:
        return None
    return lo, sweep


def cone_footprint_px(g: FrameGeometry, k: int) -> F64:
    """Jet ``k``'s footprint: a convex polygon (n, 2) in pixel coordinates (centres at
    integers, as the coma pass's rays) holding every pixel whose ray meets the cone in
    front of the camera; the whole image where no smaller one is proven.

    Plain floats rather than numpy: a frame forms one per jet, and numpy's per-call cost
    on 2- and 3-vectors is most of the time."""
    w, h = g.width_px, g.height_px
    nx, ny, nz = (float(v) for v in g.n_C_km)
    if not (g.projected and g.in_front and nz > 0.0):
        return full_image_px(w, h)
    ax, ay, az = (float(v) for v in g.jet_axes_C[k])
    na = math.sqrt(ax * ax + ay * ay + az * az)
    a = (ax / na, ay / na, az / na)
    c = float(g.jet_cos[k])
    s = math.sqrt((1.0 - c) * (1.0 + c))
    u0, v0 = nx / nz, ny / nz
    fx, fy = (float(v) for v in g.f_px)
    e1, e2 = _perp_basis(a)

    def image(v: tuple[float, ...], scale: float) -> tuple[float, float]:
        # diag(f) M v, M = [[1, 0, -u0], [0, 1, -v0]]: in pixels (diag(f) keeps a sector one)
        return fx * scale * (v[0] - u0 * v[2]), fy * scale * (v[1] - v0 * v[2])

    sec = _sector(image(a, c), image(e1, s), image(e2, s))
    if sec is None:
        return full_image_px(w, h)
    lo, sweep = sec
    cx, cy = (float(v) for v in g.c_px)
    apex = (cx + fx * u0, cy + fy * v0)
    reach = max(math.hypot(x - apex[0], y - apex[1]) for x, y in full_image_px(w, h))
    reach /= math.cos(0.5 * sweep / _FAN_STEPS)  # each chord clears the image
    fan = [apex] + [(apex[0] + reach * math.cos(lo + sweep * i / _FAN_STEPS),
                     apex[1] + reach * math.sin(lo + sweep * i / _FAN_STEPS))
                    for i in range(_FAN_STEPS + 1)]
    r = MARGIN_PX
    pts = [(x + dx, y + dy) for x, y in fan for dx, dy in ((-r, -r), (r, -r), (r, r), (-r, r))]
    return np.array(_convex_hull(pts), dtype=np.float64)


def _convex_hull(pts: list[tuple[float, float]]) -> list[tuple[float, float]]:
    """Andrew's monotone chain, counter-clockwise (x right, y up), collinear points
    dropped. Hand-written for the same reason as above: scipy's Qhull call costs more than
    the 40 points it is given."""
    p = sorted(set(pts))

    def half(seq: list[tuple[float, float]]) -> list[tuple[float, float]]:
        out: list[tuple[float, float]] = []
        for q in seq:
            while len(out) >= 2 and ((out[-1][0] - out[-2][0]) * (q[1] - out[-2][1])
                                     - (out[-1][1] - out[-2][1]) * (q[0] - out[-2][0])) <= 0.0:
                out.pop()
            out.append(q)
        return out

    lower, upper = half(p), half(p[::-1])
    return lower[:-1] + upper[:-1]
