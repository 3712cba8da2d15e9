"""High-precision reference for a whole coma ray: mpmath quadrature at 40 digits.

Independent of renderer/: the ray p(s) = o + s·d is evaluated directly in extended
precision (so the cancellation in |o + s d| for a camera 10⁵ km out costs nothing), the
nucleus (a sphere of radius R) ends the ray at its entry point found from the quadratic in
extended precision, and the outer radius R_max bounds it. mpmath.quad (tanh–sinh) runs on
pieces split at every crossing and at s_ca ± b·10ᵏ around the closest approach s_ca.

Also the first root of a ray on an axis-aligned ellipsoid (sphere: equal semi-axes), from the
quadratic at 40 digits: the reference for the nucleus's sphere/ellipsoid intersections.
"""

from __future__ import annotations

import math

import mpmath as mp

mp.mp.dps = 40


def ray_column_mp(
    o: tuple[float, float, float],
    d: tuple[float, float, float],
    s_hat: tuple[float, float, float],
    R: float,
    K1: float,
    K2: float,
    R_max: float | None = None,
) -> float:
    """∫ (1 + K1 cosθ + K2 cos²θ) / |p|² ds over the ray's coma part, in km⁻¹."""
    o_mp = [mp.mpf(c) for c in o]
    Dr = [mp.mpf(c) for c in d]
    nd = mp.sqrt(sum(c * c for c in Dr))
    Dv = [c / nd for c in Dr]
    S = [mp.mpf(c) for c in s_hat]
    ns = mp.sqrt(sum(c * c for c in S))
    S = [c / ns for c in S]
    t0 = sum(a * b for a, b in zip(o_mp, Dv, strict=True))
    oo = sum(a * a for a in o_mp)
    b2 = oo - t0 * t0
    b = mp.sqrt(b2) if b2 > 0 else mp.mpf(0)
    s_ca = -t0

    def crossings(radius: float) -> list[mp.mpf]:
        disc = t0 * t0 - (oo - mp.mpf(radius) ** 2)
        if disc <= 0:
            return []
        sq = mp.sqrt(disc)
        return [-t0 - sq, -t0 + sq]

    s_end = mp.inf
    hit = [s for s in crossings(R) if s > 0]
    if hit:
        s_end = min(hit)
    s_start = mp.mpf(0)
    if R_max is not None:
        c = crossings(R_max)
        if not c:
            return 0.0
        s_start = max(s_start, c[0])
        s_end = min(s_end, c[1])
        if s_end <= s_start:
            return 0.0

    def f(s: mp.mpf) -> mp.mpf:
        p = [o_mp[i] + s * Dv[i] for i in range(3)]
        r2 = sum(c * c for c in p)
        cos_t = sum(p[i] * S[i] for i in range(3)) / mp.sqrt(r2)
        return (1 + K1 * cos_t + K2 * cos_t * cos_t) / r2

    scale = max(b, mp.mpf("1e-9"))
    marks = {s_ca}
    m = scale * mp.mpf("1e-3")
    far = max(abs(t0), scale) * mp.mpf("1e9")
    while m < far:
        marks.update((s_ca - m, s_ca + m))
        m *= 10
    end = s_end if s_end != mp.inf else far
    pts = [s_start] + sorted(x for x in marks if s_start < x < end) + [end]
    total = mp.quad(f, pts)
    if s_end == mp.inf:
        total += mp.quad(f, [far, mp.inf])
    return float(total)


def quadric_first_root_mp(o_P, d_P, semi_axes) -> float:
    """Smallest s ≥ 0 with Σ ((o + s d)_i / a_i)² = 1, solved at 40 digits (mpmath), or inf."""
    with mp.workdps(40):
        return _quadric_first_root(o_P, d_P, semi_axes)


def _quadric_first_root(o_P, d_P, semi_axes) -> float:
    o = [mp.mpf(float(x)) for x in o_P]
    d = [mp.mpf(float(x)) for x in d_P]
    a = [mp.mpf(float(x)) for x in semi_axes]
    qa = sum(d[i] ** 2 / a[i] ** 2 for i in range(3))
    qb = 2 * sum(o[i] * d[i] / a[i] ** 2 for i in range(3))
    qc = sum(o[i] ** 2 / a[i] ** 2 for i in range(3)) - 1
    disc = qb * qb - 4 * qa * qc
    if disc < 0:
        return math.inf
    roots = sorted([(-qb - mp.sqrt(disc)) / (2 * qa), (-qb + mp.sqrt(disc)) / (2 * qa)])
    forward = [r for r in roots if r >= 0]
    return float(forward[0]) if forward else math.inf
