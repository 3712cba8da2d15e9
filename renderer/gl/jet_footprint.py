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
from scipy.spatial import ConvexHull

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


def _perp_basis(a: F64) -> tuple[F64, F64]:
    # a × x̂ or a × ŷ, written out (np.cross costs more than the rest of the footprint)
    e1 = np.array([0.0, a[2], -a[1]]) if abs(a[0]) < 0.9 else np.array([-a[2], 0.0, a[0]])
    e1 /= math.sqrt(float(e1 @ e1))
    e2 = np.array([a[1] * e1[2] - a[2] * e1[1], a[2] * e1[0] - a[0] * e1[2],
                   a[0] * e1[1] - a[1] * e1[0]])
    return e1, e2


def _cross2(u: F64, v: F64) -> float:
    return float(u[0] * v[1] - u[1] * v[0])


def _sector(m: F64, A: F64, B: F64) -> tuple[float, float] | None:
    """(start angle, sweep) [rad] of the cone over the filled ellipse m + A cos + B sin,
    or None where that cone is (or may be) the whole plane."""
    P, Q, R = _cross2(A, m), _cross2(m, B), _cross2(A, B)
    rho = math.hypot(P, Q)
    scale = (np.linalg.norm(m) + np.linalg.norm(A) + np.linalg.norm(B)) ** 2
    if not rho > abs(R) + _DEGENERATE * scale:
        return None  # the origin on or inside the ellipse (or a degenerate ellipse)
    phi0 = math.atan2(P, Q)
    dphi = math.acos(max(-1.0, min(1.0, -R / rho)))
    ends = []
    for phi in (phi0 - dphi, phi0 + dphi):
        w = m + A * math.cos(phi) + B * math.sin(phi)
        ends.append(math.atan2(w[1], w[0]))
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
    front of the camera; the whole image where no smaller one is proven."""
    w, h = g.width_px, g.height_px
    n = np.asarray(g.n_C_km, dtype=np.float64)
    if not (g.projected and g.in_front and n[2] > 0.0):
        return full_image_px(w, h)
    a = np.asarray(g.jet_axes_C[k], dtype=np.float64)
    a = a / np.linalg.norm(a)
    c = float(g.jet_cos[k])
    s = math.sqrt((1.0 - c) * (1.0 + c))
    p0 = n[:2] / n[2]
    M = np.array([[1.0, 0.0, -p0[0]], [0.0, 1.0, -p0[1]]])
    f = np.asarray(g.f_px, dtype=np.float64)
    e1, e2 = _perp_basis(a)
    # In pixel units (diag(f) keeps the sector a sector): the ellipse's centre and axes.
    m, A, B = (f * (M @ v) for v in (c * a, s * e1, s * e2))
    sec = _sector(m, A, B)
    if sec is None:
        return full_image_px(w, h)
    lo, sweep = sec
    apex = np.asarray(g.c_px, dtype=np.float64) + f * p0
    corners = full_image_px(w, h)
    reach = float(np.max(np.linalg.norm(corners - apex, axis=1)))
    reach /= math.cos(0.5 * sweep / _FAN_STEPS)  # each chord clears the image
    angles = lo + sweep * np.linspace(0.0, 1.0, _FAN_STEPS + 1)
    fan = np.vstack([apex, apex + reach * np.stack([np.cos(angles), np.sin(angles)], axis=1)])
    offsets = MARGIN_PX * np.array([[-1.0, -1.0], [1.0, -1.0], [1.0, 1.0], [-1.0, 1.0]])
    pts = (fan[:, None, :] + offsets[None, :, :]).reshape(-1, 2)
    return _convex_hull(pts)


def _convex_hull(pts: F64) -> F64:
    """The hull's vertices, counter-clockwise (scipy's 2-D order)."""
    return pts[ConvexHull(pts).vertices]
