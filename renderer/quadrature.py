"""Numeric line-of-sight quadrature of the coma: the seed paper's method, as a price list.

The seed paper integrated the dust density along each pixel's ray numerically in MATLAB,
with samples denser where the density changes fast. Here the same idea is vectorised:
on each ray segment the nodes are Gauss–Legendre points in w = asinh(x/b), so the node
spacing dx = r·dw is proportional to the distance from the nucleus — the scale length of
a 1/r² density (|∇ρ|/ρ = 2/r). The density is evaluated bin by bin at the sample points
p = q + x·d (:func:`renderer.coma_model.density`), independently of the closed form's
I0/I1/I2 decomposition, so this is both a cross-check of the closed form and the
accuracy-vs-samples curve of the numeric approach.

Assumptions and limitations: ``n_samples`` nodes per non-empty segment (a ray has one
segment unless it passes through a shadow or a mesh's neck); an unbounded segment is cut
where its remaining tail is below e⁻³⁰ of the integrand's scale.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from renderer.coma_model import density
from renderer.phase import phase_function
from renderer.ray_segments import coma_segments, ray_geometry
from renderer.scene import Coma, Sun

__all__ = ["quadrature_i_over_f"]

F64 = NDArray[np.float64]
_TAIL_W = 30.0


def quadrature_i_over_f(
    coma: Coma,
    sun: Sun,
    o_N_km: F64,
    d_N: F64,
    R_inner_km: float,
    n_samples: int = 64,
    s_stop_km: F64 | None = None,
    shadow: bool = False,
) -> F64:
    """The coma's I/F along each ray by ``n_samples``-point quadrature per segment."""
    if n_samples < 1:
        raise ValueError(f"n_samples must be ≥ 1, got {n_samples}")
    o = np.asarray(o_N_km, dtype=np.float64)
    d = np.asarray(d_N, dtype=np.float64).reshape(-1, 3)
    s_hat = sun.s_hat
    g = ray_geometry(o, d, s_hat)
    x_a, x_z = coma_segments(g, R_inner_km, coma.R_max_km, s_stop_km, shadow)
    q = np.cross(d, np.cross(o, d))  # closest-approach points, without cancellation
    nodes, weights = np.polynomial.legendre.leggauss(n_samples)
    scale = np.maximum(g.b, 1e-12 * np.maximum(np.abs(g.t0), 1.0))
    total = np.zeros(d.shape[0])
    for j in range(x_a.shape[1]):
        lo, hi = x_a[:, j], x_z[:, j]
        live = hi > lo
        if not np.any(live):
            continue
        w_a = np.arcsinh(lo[live] / scale[live])
        w_b = np.where(
            np.isinf(hi[live]),
            np.maximum(w_a, 0.0) + _TAIL_W,
            np.arcsinh(np.where(np.isinf(hi[live]), 0.0, hi[live]) / scale[live]),
        )
        mid, half = 0.5 * (w_a + w_b), 0.5 * (w_b - w_a)
        w = mid[:, None] + half[:, None] * nodes[None, :]  # (m, n)
        x = scale[live, None] * np.sinh(w)
        jac = scale[live, None] * np.cosh(w) * half[:, None]  # dx/dw · dw/dt
        p = q[live, None, :] + x[..., None] * d[live, None, :]
        column = np.zeros_like(x)
        for bin_ in coma.bins:
            column += bin_.albedo * bin_.cross_section_km2 * density(bin_, p, s_hat, coma.activity)
        total[live] += np.sum(column * jac * weights[None, :], axis=1)
    alpha = np.arccos(np.clip(-(d @ s_hat), -1.0, 1.0))
    return phase_function(coma.phase, alpha) * total
