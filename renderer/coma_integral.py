"""The closed-form line-of-sight column integrals of a 1/r² coma, in numerically stable form.

Along a ray p(x) = q + x·d (|d| = 1, q ⟂ d the closest-approach point, b = |q| the impact
parameter, r² = x² + b²) the EDCM density ρ = C/r² (1 + K1 cosθ + K2 cos²θ) with
cosθ = p̂·ŝ = (bγ + xδ)/r, γ = q̂·ŝ, δ = d·ŝ, integrates to C·(I0 + K1·I1 + K2·I2) with

    I0 = ∫ dx/r²,  I1 = ∫ (bγ + xδ)/r³ dx,  I2 = ∫ (bγ + xδ)²/r⁴ dx        (DESIGN.md §4)

Substituting x = b·tanφ (the angle seen from the nucleus) turns each into 1/b times a
trigonometric polynomial in φ:

    I0 = Δφ / b
    I1 = γ [x/r] / b − δ [1/r]
    I2 = (γ² + δ²)/2 · I0 + (γ² − δ²)/2 · [x/r²] − γδ b [1/r²]

where [f] = f(x_b) − f(x_a). The textbook antiderivatives (atan(x/b)/b, βx/(b²r),
atan(x/b)/(2b³) …) are exact but cancel catastrophically for grazing and far rays. Here
every difference is written without subtracting nearly equal numbers:

- Δφ = atan2(b·D, b² + x_a x_b), D = x_b − x_a (atan(u) − atan(v) = arg((1+iu)(1−iv)),
  exact for all u, v), and where z = bD/(b² + x_a x_b) ≤ 1, Δφ/b = D/(b² + x_a x_b) ·
  atan(z)/z, so b → 0 has no 0/0;
- [1/r] = −D·S / ((r_a + r_b) r_a r_b), S = x_a + x_b;
- [x/r] = b² D S / ((x_b r_a + x_a r_b) r_a r_b) when x_a, x_b have one sign (the b² then
  cancels the 1/b² of the γ term analytically), a plain sum of same-sign terms otherwise;
- [1/r²] = −D S / (r_a² r_b²),  [x/r²] = D (b² − x_a x_b) / (r_a² r_b²).

x_b = +∞ (a ray leaving an unbounded coma) has its own limits. The results are
absolute-accurate to a few ulp of I0, which bounds the relative error of the total
(since |I1|, |I2| ≤ I0 and the angular factor is non-negative).

Assumptions and limitations: x_a is finite; a segment that crosses x = 0 must have b > 0
(rays through the nucleus centre are cut by the nucleus, see :mod:`renderer.ray_segments`).
Empty segments (x_a ≥ x_b) contribute zero. float64 only: the GL shader has its own
float32 forms of the same expressions.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

__all__ = ["column_integrals", "atan_over_z"]

F64 = NDArray[np.float64]


def atan_over_z(z: ArrayLike) -> F64:
    """atan(z)/z, continuous at z = 0 (series below 1e-4, where the next term is < 1e-17)."""
    z = np.asarray(z, dtype=np.float64)
    small = np.abs(z) < 1e-4
    z_safe = np.where(small, 1.0, z)
    z2 = z * z
    return np.where(small, 1.0 - z2 / 3.0 + z2 * z2 / 5.0, np.arctan(z_safe) / z_safe)


def column_integrals(
    b: ArrayLike, x_a: ArrayLike, x_b: ArrayLike, gamma: ArrayLike, delta: ArrayLike
) -> tuple[F64, F64, F64]:
    """I0, I1, I2 of one segment [x_a, x_b] per ray (broadcast), units km⁻¹.

    ``b`` impact parameter [km] (≥ 0), ``x_a``/``x_b`` segment ends measured from the
    closest-approach point along the ray [km] (``x_b`` may be +inf), ``gamma`` = q̂·ŝ,
    ``delta`` = d·ŝ.

    >>> i0, i1, i2 = column_integrals(1.0, -1e3, np.inf, 0.0, 0.0)
    >>> round(float(i0), 6)  # ∫_{-1000}^{∞} dx/(x²+1) ≈ π − 1e-3
    3.140593
    """
    b, x_a, x_b, gamma, delta = np.broadcast_arrays(
        *(np.asarray(v, dtype=np.float64) for v in (b, x_a, x_b, gamma, delta))
    )
    shape = b.shape
    b, x_a, x_b, gamma, delta = (v.reshape(-1) for v in (b, x_a, x_b, gamma, delta))
    live = x_b > x_a  # empty segments (x_a ≥ x_b, or NaN) contribute zero
    infinite = np.isinf(x_b)
    # Each branch is evaluated on its own rays only (most rays of an unbounded coma end at
    # +∞, most others are finite): the same expressions element by element, half the work.
    out = np.zeros((3, b.size))
    for sel, branch in ((live & ~infinite, _finite), (live & infinite, _infinite)):
        idx = np.flatnonzero(sel)
        if idx.size:
            out[:, idx] = branch(b[idx], x_a[idx], x_b[idx], gamma[idx], delta[idx])
    return out[0].reshape(shape), out[1].reshape(shape), out[2].reshape(shape)


def _moments(
    b: F64, gamma: F64, delta: F64, i0: F64, g_xr_over_b: F64, inv_r: F64, inv_r2: F64, x_r2: F64
) -> tuple[F64, F64, F64]:
    """I0, I1, I2 from the segment's bracketed differences (module doc)."""
    i1 = g_xr_over_b - delta * inv_r
    g2, d2 = gamma * gamma, delta * delta
    i2 = 0.5 * (g2 + d2) * i0 + 0.5 * (g2 - d2) * x_r2 - gamma * delta * b * inv_r2
    return i0, i1, i2


def _finite(b: F64, x_a: F64, x_b: F64, gamma: F64, delta: F64) -> tuple[F64, F64, F64]:
    """A segment with x_a < x_b < ∞."""
    with np.errstate(all="ignore"):
        # Where a sub-branch is not selected its value may be inf/nan; the selected one
        # never is.
        D = x_b - x_a
        S = x_b + x_a
        r_a = np.hypot(x_a, b)
        r_b = np.hypot(x_b, b)
        b2 = b * b
        den = b2 + x_a * x_b
        b_pos = np.where(b > 0, b, 1.0)
        # atan(z)/z form only where z ≤ 1 (there b may be 0); elsewhere b > 0 is not tiny
        # against the segment, and the plain atan2/b is exact.
        den_safe = np.where(den > 0, den, 1.0)
        z = b * D / den_safe
        i0 = np.where(
            (den > 0) & (z <= 1.0),
            D / den_safe * atan_over_z(np.minimum(z, 1.0)),
            np.arctan2(b * D, den) / b_pos,
        )
        g_xr_over_b = np.where(
            x_a * x_b > 0,
            gamma * b * D * S / ((x_b * r_a + x_a * r_b) * r_a * r_b),
            gamma * (x_b / r_b - x_a / r_a) / b_pos,
        )
        inv_r = -D * S / ((r_a + r_b) * r_a * r_b)
        ra2rb2 = (r_a * r_b) ** 2
        return _moments(b, gamma, delta, i0, g_xr_over_b, inv_r, -D * S / ra2rb2,
                        D * (b2 - x_a * x_b) / ra2rb2)


def _infinite(b: F64, x_a: F64, x_b: F64, gamma: F64, delta: F64) -> tuple[F64, F64, F64]:
    """A segment [x_a, +∞): a ray leaving an unbounded coma."""
    with np.errstate(all="ignore"):
        r_a = np.hypot(x_a, b)
        b_pos = np.where(b > 0, b, 1.0)
        xa_pos = x_a > 0
        use_series = xa_pos & (b <= x_a)
        xa_safe = np.where(use_series, x_a, 1.0)
        i0 = np.where(
            use_series,
            atan_over_z(b / xa_safe) / xa_safe,
            np.arctan2(b, x_a) / b_pos,
        )
        g_xr_over_b = np.where(
            xa_pos,
            gamma * b / ((r_a + x_a) * r_a),
            gamma * (1.0 - x_a / r_a) / b_pos,
        )
        return _moments(b, gamma, delta, i0, g_xr_over_b, -1.0 / r_a, -1.0 / (r_a * r_a),
                        -x_a / (r_a * r_a))
