"""Jets: where a ray runs inside a cone of enhanced dust density, in closed form.

A jet is a one-sided circular cone with its apex at the nucleus centre, unit axis â (in N:
â_N = dcm_PNᵀ â_P, so it turns with the nucleus) and half-angle θ_j. A point p is inside
when p·â ≥ |p| cos θ_j. Inside, every bin's density gains strength · C_i/r² (the isotropic
part; no K1/K2 factor), so the extra I/F along a ray is Φ(α) · strength · W0 · I0 over the
ray's coma segments cut to the cone (:mod:`renderer.coma`).

Along the ray p(x) = q + x d (q ⟂ d, |q| = b, the closest-approach frame of
:mod:`renderer.ray_segments`), with α = q·â, β = d·â, c = cos θ_j, the double cone is the
quadratic inequality

    Q(x) = A x² + 2 B x + C ≥ 0,   A = (β − c)(β + c),  B = αβ,  C = (α − cb)(α + cb),

(squaring α + βx ≥ c √(b² + x²)), and the one-sided cone adds α + βx ≥ 0. Q's roots use
the cancellation-free pair q/A, C/q with q = −(B + sgn(B)√(B² − AC)) (Press et al.,
Numerical Recipes §5.6), so A → 0 (a ray parallel to the cone wall) sends one root to
±∞ without 0/0, and the linear and degenerate cases fall out of the same expressions.
Each interval of Q ≥ 0 lies on one side of the apex's plane p·â = 0 (that plane meets
the double cone only at the apex), so intersecting it with the half-line α + βx ≥ 0
picks the forward nappe exactly.

Assumptions and limitations: overlapping cones add (each jet adds its own strength);
0 < θ_j < 90° (the scene model enforces it); the cone is not cut by the nucleus's shadow
separately (the shadow cuts the ray's segments before the cone does).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from renderer.coma_integral import column_integrals
from renderer.ray_segments import ray_geometry
from renderer.scene import Jets

__all__ = ["jet_axes_N", "cone_intervals", "jet_column_i0"]

F64 = NDArray[np.float64]


def jet_axes_N(jets: Jets, dcm_PN: F64) -> tuple[F64, F64]:
    """Unit cone axes in N (m, 3) and cos of the half-angles (m,)."""
    axes_P = np.array([s.axis_P for s in jets.sources], dtype=np.float64).reshape(-1, 3)
    axes_N = axes_P @ np.asarray(dcm_PN, dtype=np.float64)  # rows: dcm_PNᵀ a_P
    cos_half = np.cos(np.radians([s.half_angle_deg for s in jets.sources]))
    return axes_N, np.asarray(cos_half, dtype=np.float64).reshape(-1)


def cone_intervals(b: F64, alpha: F64, beta: F64, cos_half: float) -> tuple[F64, F64, F64, F64]:
    """The ray's x-intervals inside the one-sided cone: (lo1, hi1, lo2, hi2), each (n,).

    ``b`` impact parameter, ``alpha`` = q·â, ``beta`` = d·â. Empty intervals come back
    with hi ≤ lo (or NaN ends), which :func:`renderer.coma_integral.column_integrals`
    treats as zero; ends may be ±inf.
    """
    b, alpha, beta = (np.asarray(v, dtype=np.float64) for v in (b, alpha, beta))
    c = float(cos_half)
    inf = np.inf
    A = (beta - c) * (beta + c) + 0.0  # + 0.0: −0 → +0, so q/A takes the A → 0⁺ side
    B = alpha * beta
    C = (alpha - c * b) * (alpha + c * b)
    with np.errstate(all="ignore"):
        disc = B * B - A * C
        sq = np.sqrt(np.clip(disc, 0.0, None))
        qq = -(B + np.where(B >= 0, sq, -sq))
        r1 = qq / A
        r2 = C / qq
        lo = np.fmin(r1, r2)
        hi = np.fmax(r1, r2)
        # A ≥ 0: Q ≥ 0 outside the roots (everywhere when there are none); A < 0: between.
        # qq = 0: B = 0 and no distinct roots, Q = A x² + C with AC ≥ 0: everywhere when
        # C > 0, or C = 0 and A ≥ 0 (a ray through the apex inside the cone's angle).
        degenerate = qq == 0
        real = disc > 0
        up = A >= 0
        lo1 = np.where(up, -inf, lo)
        hi1 = np.where(up, np.where(real, lo, inf), np.where(real, hi, -inf))
        lo2 = np.where(up & real, hi, inf)
        hi2 = np.full_like(lo2, inf)
        all_x = degenerate & ((C > 0) | ((C == 0) & (A >= 0)))
        none_x = degenerate & ~all_x
        lo1 = np.where(all_x, -inf, np.where(none_x, inf, lo1))
        hi1 = np.where(all_x, inf, np.where(none_x, -inf, hi1))
        lo2 = np.where(degenerate, inf, lo2)
        # The forward nappe: α + βx ≥ 0.
        x_h = -alpha / np.where(beta != 0, beta, 1.0)
        h_lo = np.where(beta > 0, x_h, np.where(beta < 0, -inf, np.where(alpha > 0, -inf, inf)))
        h_hi = np.where(beta < 0, x_h, np.where(beta > 0, inf, np.where(alpha > 0, inf, -inf)))
        lo1, hi1 = np.maximum(lo1, h_lo), np.minimum(hi1, h_hi)
        lo2, hi2 = np.maximum(lo2, h_lo), np.minimum(hi2, h_hi)
    return lo1, hi1, lo2, hi2


def jet_column_i0(
    o_N_km: F64, d_N: F64, x_a: F64, x_z: F64, axes_N: F64, cos_half: F64
) -> F64:
    """Σ over jets and segments of I0 over (segment ∩ cone) [km⁻¹], per ray (n,).

    ``x_a``, ``x_z`` (n, k): the ray's coma segments from
    :func:`renderer.ray_segments.coma_segments`.
    """
    d = np.asarray(d_N, dtype=np.float64).reshape(-1, 3)
    total = np.zeros(d.shape[0])
    for axis, c in zip(np.asarray(axes_N).reshape(-1, 3), np.asarray(cos_half).reshape(-1),
                       strict=True):
        g = ray_geometry(o_N_km, d, axis)  # gamma = q̂·â, delta = d·â
        alpha = g.b * g.gamma
        for lo, hi in _pairs(cone_intervals(g.b, alpha, g.delta, c)):
            for k in range(x_a.shape[1]):
                a = np.maximum(x_a[:, k], lo)
                z = np.minimum(x_z[:, k], hi)
                a = np.where(np.isnan(a), np.inf, a)
                z = np.where(np.isnan(z), -np.inf, z)
                # Only the segment's start can be −∞ here if the cone's is; coma segments
                # start at the camera (finite), so a is finite wherever z > a.
                i0, _, _ = column_integrals(g.b, np.where(z > a, a, 0.0), np.where(z > a, z, 0.0),
                                            0.0, 0.0)
                total += i0
    return total


def _pairs(iv: tuple[F64, F64, F64, F64]) -> tuple[tuple[F64, F64], tuple[F64, F64]]:
    return (iv[0], iv[1]), (iv[2], iv[3])
