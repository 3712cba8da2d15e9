"""Ray geometry for the coma integral: closest-approach frame and the lit, unoccluded segments.

For a ray p(s) = o + s·d (s ≥ 0 from the camera) the coma integral runs over the parts of
the ray that are (a) inside the coma's outer radius R_max, (b) outside the inner sphere of
radius R (where the EDCM density is defined), (c) in front of the first nucleus-surface hit
and, optionally, (d) outside the nucleus's shadow cylinder. All intervals are expressed in
x = s + o·d, the coordinate from the closest-approach point, which is what the closed form
of :mod:`renderer.coma_integral` takes.

The closest-approach geometry comes from cross products (b = |o × d|, q = d × (o × d)), not
from o − (o·d)d, which loses every digit of b when |o| ≫ b (a camera 10⁵ km out looking at a
limb 1 m off). Sphere chords use √((R − b)(R + b)).

Assumptions and limitations: the shadow is that of the sphere of radius R (a mesh's own
shadow is approximated by its inner sphere); the Sun is at infinity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

__all__ = ["RayGeometry", "ray_geometry", "coma_segments", "subtract_interval"]

F64 = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class RayGeometry:
    """Per-ray closest-approach quantities (arrays of shape (n,)).

    ``t0`` = o·d [km] (so the camera sits at x = t0), ``b`` impact parameter [km],
    ``gamma`` = q̂·ŝ, ``delta`` = d·ŝ.
    """

    t0: F64
    b: F64
    gamma: F64
    delta: F64


def ray_geometry(o_N: F64, d_N: F64, s_hat_N: F64) -> RayGeometry:
    """Closest-approach frame of each ray from camera position ``o_N`` (3,) along unit ``d_N``."""
    o = np.asarray(o_N, dtype=np.float64)
    d = np.asarray(d_N, dtype=np.float64).reshape(-1, 3)
    s = np.asarray(s_hat_N, dtype=np.float64)
    c = np.cross(o, d)
    b = np.linalg.norm(c, axis=1)
    q = np.cross(d, c)  # = o − (o·d) d, without the cancellation
    with np.errstate(invalid="ignore", divide="ignore"):
        gamma = np.where(b > 0, (q @ s) / np.where(b > 0, b, 1.0), 0.0)
    return RayGeometry(t0=d @ o, b=b, gamma=gamma, delta=d @ s)


def _chord_half(R: float, b: F64) -> F64:
    """√(R² − b²) for b < R, NaN otherwise."""
    with np.errstate(invalid="ignore"):
        return np.where(b < R, np.sqrt(np.clip((R - b) * (R + b), 0.0, None)), np.nan)


def subtract_interval(a: F64, z: F64, c1: F64, c2: F64) -> tuple[F64, F64, F64, F64]:
    """[a, z] minus (c1, c2) as two intervals; NaN c1/c2 (nothing to remove) leaves [a, z].

    Empty results come back with end ≤ start, which the integrals treat as zero.
    """
    none = np.isnan(c1) | np.isnan(c2) | ~(c2 > c1)
    lo_end = np.where(none, z, np.minimum(z, c1))
    hi_start = np.where(none, z, np.maximum(a, c2))
    return a, lo_end, hi_start, z


def _shadow_interval(g: RayGeometry, R: float) -> tuple[F64, F64]:
    """x-interval of the ray inside the nucleus's shadow (cylinder of radius R behind it).

    Inside: |p|² − (p·ŝ)² < R² and p·ŝ < 0, with p·ŝ = bγ + xδ. The first is
    A x² + B x + C < 0 with A = 1 − δ², B = −2βδ, C = b²(1 − γ²) − R².
    """
    beta = g.b * g.gamma
    A = np.clip(1.0 - g.delta * g.delta, 0.0, None)
    B = -2.0 * beta * g.delta
    C = g.b * g.b * (1.0 - g.gamma * g.gamma) - R * R
    with np.errstate(all="ignore"):
        disc = B * B - 4.0 * A * C
        sq = np.sqrt(np.clip(disc, 0.0, None))
        qq = -0.5 * (B + np.where(B >= 0, sq, -sq))
        r1 = qq / A
        r2 = C / qq
        lo_c = np.minimum(r1, r2)
        hi_c = np.maximum(r1, r2)
        parallel = A < 1e-15
        # Ray along the shadow axis: inside everywhere or nowhere.
        lo_c = np.where(
            parallel, np.where(C < 0, -np.inf, np.nan), np.where(disc > 0, lo_c, np.nan)
        )
        hi_c = np.where(parallel, np.where(C < 0, np.inf, np.nan), np.where(disc > 0, hi_c, np.nan))
        # Half-space p·ŝ < 0: x < −β/δ for δ > 0, x > −β/δ for δ < 0.
        x_half = -beta / np.where(g.delta != 0, g.delta, 1.0)
        lo_h = np.where(g.delta > 0, -np.inf, np.where(g.delta < 0, x_half, -np.inf))
        hi_h = np.where(g.delta > 0, x_half, np.inf)
        dark_everywhere = (g.delta == 0) & (beta < 0)
        lit_everywhere = (g.delta == 0) & (beta >= 0)
        lo_h = np.where(dark_everywhere, -np.inf, lo_h)
        hi_h = np.where(dark_everywhere, np.inf, hi_h)
        lo = np.maximum(lo_c, lo_h)
        hi = np.minimum(hi_c, hi_h)
        hit = (hi > lo) & ~lit_everywhere
    return np.where(hit, lo, np.nan), np.where(hit, hi, np.nan)


def coma_segments(
    g: RayGeometry,
    R_inner_km: float,
    R_max_km: float | None = None,
    s_stop_km: F64 | None = None,
    shadow: bool = False,
) -> tuple[F64, F64]:
    """The integration segments of each ray as (x_start, x_end) arrays of shape (n, k).

    ``s_stop_km`` ends each ray (the nucleus surface hit from the camera, inf for none);
    for a sphere nucleus pass None and the inner sphere's own entry point is used, exactly.
    """
    n = g.b.shape[0]
    x_a = g.t0.copy()
    x_z = np.full(n, np.inf)
    if R_max_km is not None:
        h_max = _chord_half(R_max_km, g.b)
        outside = np.isnan(h_max)
        x_a = np.where(outside, 0.0, np.maximum(x_a, -np.nan_to_num(h_max)))
        x_z = np.where(outside, 0.0, np.nan_to_num(h_max))
    if s_stop_km is not None:
        s_stop = np.asarray(s_stop_km, dtype=np.float64)
        x_z = np.where(np.isfinite(s_stop), np.minimum(x_z, g.t0 + s_stop), x_z)
    h_in = _chord_half(R_inner_km, g.b)
    # Rays that hit the inner sphere from outside stop at its entry (x = −h); a camera
    # cannot be inside it (checked by the caller), so t0 < −h for every hitting ray.
    hits_inner = ~np.isnan(h_in) & (g.t0 < np.nan_to_num(-h_in, nan=-np.inf))
    if s_stop_km is None:
        x_z = np.where(hits_inner, np.minimum(x_z, -np.nan_to_num(h_in)), x_z)
        starts, ends = [x_a], [x_z]
    else:
        a1, z1, a2, z2 = subtract_interval(x_a, x_z, -h_in, h_in)
        starts, ends = [a1, a2], [z1, z2]
    if shadow:
        c1, c2 = _shadow_interval(g, R_inner_km)
        new_s, new_e = [], []
        for a, z in zip(starts, ends, strict=True):
            p1, q1, p2, q2 = subtract_interval(a, z, c1, c2)
            new_s += [p1, p2]
            new_e += [q1, q2]
        starts, ends = new_s, new_e
    return np.stack(starts, axis=1), np.stack(ends, axis=1)
