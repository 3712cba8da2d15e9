"""A cone's discriminant per pixel in float32, stable at the cone's apparent edge.

The cone test of :mod:`renderer.jets` turns on e = (s b)² − κ² (s = sin θ, b = |c|,
κ = c·â, c = n × d): where a ray grazes the cone's wall, e → 0 and the sliver inside goes
as √e. Formed from a float32 ray, e carries an absolute error ~1e-7 (s b)² (the ray's
direction is good to ~1e-7 of its offset from the nucleus's image), which √e amplifies:
the reason the coma pass once redid those rays in float64.

With the nucleus projected (:mod:`renderer.gl.view`), the shader's c is linear in the
pixel's offset from the nucleus's image: c = n_z J δ / |w|, δ = diag(1/f)(px − p₀),
J = [[0, −1], [1, 0], [−v₀, u₀]]. So e = (n_z/|w|)² δ_pxᵀ H δ_px with the 2 × 2 form

    H = F (s² JᵀJ − k kᵀ) F,   k = Jᵀ â,   F = diag(1/fx, 1/fy),

whose null lines through p₀ are the cone's apparent outline. Factored in float64 on the
CPU — H = λ₁ u uᵀ + λ₂ v vᵀ; indefinite: δᵀHδ = (L₁·δ)(L₂·δ) with L₁,₂ = √λ₁ u ± √−λ₂ v;
definite: σ((L₁·δ)² + (L₂·δ)²), no cancellation — e is a product of two distances to the
outline, and each L·δ_px = L·J_px + φ (J_px = px − floor(p₀), an exact integer vector;
φ = −L·frac(p₀) in float64) is summed exactly in float32: L is sent split into two
12-bit halves and a remainder, J_px split likewise (Veltkamp) in the shader (Dekker's product,
Knuth's two-sum; GLSL ``precise`` keeps the order — the accuracy does not depend on
llvmpipe's ``fma``, which is not fused). Each distance is then good to ~1e-7 of itself
plus ~1e-14 of |L||J|, wherever the pixel lies: e to ~1e-7 relative instead of 1e-7 of
(s b)², which is what the sliver's length needs (the roots' other inputs enter without
cancellation).

Assumptions and limitations: the nucleus projected (``FrameGeometry.projected``); else the
coma pass keeps its float64 redo near the edge. Offsets below 2²⁴ px.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from renderer.gl.view import FrameGeometry

__all__ = ["OUTLINE_GLSL", "outline_form", "outline_uniforms"]

F64 = NDArray[np.float64]

OUTLINE_GLSL = """
// renderer.gl.jet_outline: e = u_e_scale * |w|^-2 * Q, Q from two exact-sum distances.
// Per cone k (N_JETS of them):
uniform vec4 u_L_hi[N_JETS];  // (L1, L2) float32, split below into 12-bit halves
uniform vec4 u_L_hh[N_JETS];
uniform vec4 u_L_hl[N_JETS];
uniform vec4 u_L_lo[N_JETS];  // the float32 remainders L - L_hi
uniform vec4 u_phi[N_JETS];   // (phi1 high, phi2 high, phi1 low, phi2 low)
uniform float u_e_mode[N_JETS];  // 0: Q = t1 t2; +-1: Q = mode (t1^2 + t2^2)
uniform float u_e_scale;      // n_z^2 [km^2]
void two_sum(float x, float y, out float s, out float err) {
    precise float ss = x + y;
    precise float bb = ss - x;
    precise float ee = (x - (ss - bb)) + (y - bb);
    s = ss; err = ee;
}
// L.J + phi: Dekker's exact products (L and J split as hh + hl, jh + jl into leading and
// trailing 12 bits) and Knuth's two-sum, the rounding errors summed in the tail.
float line_distance(vec2 hi, vec2 hh, vec2 hl, vec2 lo, float phi, float phi_lo,
                    vec2 J, vec2 jh, vec2 jl) {
    precise float px_ = hi.x * J.x;
    precise float ex = ((hh.x * jh.x - px_) + hh.x * jl.x + hl.x * jh.x) + hl.x * jl.x;
    precise float py_ = hi.y * J.y;
    precise float ey = ((hh.y * jh.y - py_) + hh.y * jl.y + hl.y * jh.y) + hl.y * jl.y;
    float s1, e1, s2, e2;
    two_sum(px_, py_, s1, e1);
    two_sum(s1, phi, s2, e2);
    precise float tail = ((ex + ey) + (e1 + e2)) + (dot(lo, J) + phi_lo);
    precise float t = s2 + tail;
    return t;
}
// The discriminant e of this fragment's ray for cone k.
float outline_e(vec2 px, float inv_norm2, int k) {
    vec2 J = px - u_px_int;               // exact: integers
    precise vec2 jt = 4097.0 * J;         // Veltkamp: jh the leading 12 bits of J
    precise vec2 jh = jt - (jt - J);
    precise vec2 jl = J - jh;
    vec4 hi = u_L_hi[k], hh = u_L_hh[k], hl = u_L_hl[k], lo = u_L_lo[k], phi = u_phi[k];
    float t1 = line_distance(hi.xy, hh.xy, hl.xy, lo.xy, phi.x, phi.z, J, jh, jl);
    float t2 = line_distance(hi.zw, hh.zw, hl.zw, lo.zw, phi.y, phi.w, J, jh, jl);
    float mode = u_e_mode[k];
    float Q = mode == 0.0 ? t1 * t2 : mode * (t1 * t1 + t2 * t2);
    return u_e_scale * inv_norm2 * Q;
}
"""


def outline_form(g: FrameGeometry, k: int) -> tuple[F64, F64, float]:
    """(L1, L2, mode) of jet ``k``: δ_pxᵀHδ_px = (L1·δ)(L2·δ) (mode 0) or
    mode · ((L1·δ)² + (L2·δ)²) (mode ±1), δ_px [px] from the nucleus's image."""
    u0, v0 = g.uv_n
    a = np.asarray(g.jet_axes_C[k], dtype=np.float64)
    c = float(g.jet_cos[k])
    s2 = (1.0 - c) * (1.0 + c)
    J = np.array([[0.0, -1.0], [1.0, 0.0], [-v0, u0]])
    kv = J.T @ a
    F = np.diag(1.0 / np.asarray(g.f_px, dtype=np.float64))
    H = F @ (s2 * (J.T @ J) - np.outer(kv, kv)) @ F
    lam, vec = np.linalg.eigh(H)  # ascending: lam[0] <= lam[1]
    u, v = vec[:, 1], vec[:, 0]
    if lam[1] > 0.0 > lam[0]:
        r1, r2 = math.sqrt(lam[1]), math.sqrt(-lam[0])
        return r1 * u + r2 * v, r1 * u - r2 * v, 0.0
    sign = 1.0 if lam[1] > 0.0 else -1.0
    return math.sqrt(abs(lam[1])) * u, math.sqrt(abs(lam[0])) * v, sign


def _split12(x: NDArray[np.float32]) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
    """Veltkamp's split of float32 ``x`` into two halves of ≤ 12 significant bits."""
    x = x.astype(np.float32)
    t = np.float32(4097.0) * x
    hi = t - (t - x)
    return hi, x - hi


def outline_uniforms(g: FrameGeometry, cones: list[int]) -> dict[str, np.ndarray | float]:
    """The ``OUTLINE_GLSL`` uniforms of the jets ``cones`` for frame ``g`` (projected):
    float32 arrays in the shader's layout, and the scalar ``u_e_scale``."""
    rows: dict[str, list[np.ndarray]] = {n: [] for n in ("u_L_hi", "u_L_hh", "u_L_hl",
                                                         "u_L_lo", "u_phi", "u_e_mode")}
    frac = np.asarray(g.px_n_frac, dtype=np.float64)
    for k in cones:
        L1, L2, mode = outline_form(g, k)
        L = np.concatenate([L1, L2])
        hi = L.astype(np.float32)
        hh, hl = _split12(hi)
        phi = -np.array([L1 @ frac, L2 @ frac])
        phi_hi = phi.astype(np.float32)
        phi_lo = (phi - phi_hi.astype(np.float64)).astype(np.float32)
        rows["u_L_hi"].append(hi)
        rows["u_L_hh"].append(hh)
        rows["u_L_hl"].append(hl)
        rows["u_L_lo"].append((L - hi.astype(np.float64)).astype(np.float32))
        rows["u_phi"].append(np.concatenate([phi_hi, phi_lo]))
        rows["u_e_mode"].append(np.array([mode], dtype=np.float32))
    out: dict[str, np.ndarray | float] = {
        n: np.concatenate(v).astype(np.float32) for n, v in rows.items()}
    nz = float(g.n_C_km[2])
    out["u_e_scale"] = nz * nz
    return out
