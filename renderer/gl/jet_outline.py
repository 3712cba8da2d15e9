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
outline. Each is summed exactly in float32 about an integer reference pixel P near the
image's centre: L·δ_px = L·J + φ, J = px − P an integer vector of ≤ ``j_bits`` bits,
φ = L·(P − p₀) in float64 (sent as high + low float32). L is sent cut into a head and a
middle of 24 − ``j_bits`` significant bits each (so head·J and middle·J are exact float32
products) and a float32 tail; the two head products and φ's high part are added with
Knuth's two-sum (GLSL ``precise`` keeps the order), the rest summed plainly — its
rounding is ~2⁻⁵⁰ of |L||J|. Each distance is then good to ~1e-7 of itself plus
~1e-14 of |L||J| wherever the pixel lies: e to ~1e-7 relative instead of 1e-7 of (s b)²,
which is what the sliver's length needs (the roots' other inputs enter without
cancellation). (llvmpipe's ``fma`` is not fused, so Dekker's fma-free products would be
the alternative; the cut is cheaper.)

Assumptions and limitations: the nucleus projected (``FrameGeometry.projected``); else the
coma pass keeps its float64 redo near the edge. Images up to 2²² px a side.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from renderer.gl.view import FrameGeometry

__all__ = ["OUTLINE_GLSL", "cut", "outline_form", "outline_uniforms", "reference_px"]

F64 = NDArray[np.float64]

OUTLINE_GLSL = """
// renderer.gl.jet_outline: e = u_e_scale * |w|^-2 * Q, Q from two exactly summed distances.
uniform vec2 u_ref_px;         // the integer reference pixel P
uniform float u_e_scale;       // n_z^2 [km^2]
// Per cone k (N_JETS of them), lines (L1, L2) as (x1, y1, x2, y2):
uniform vec4 u_L_hh[N_JETS];   // heads: head . J exact
uniform vec4 u_L_hl[N_JETS];   // middles: middle . J exact
uniform vec4 u_L_lo[N_JETS];   // the float32 tails
uniform vec4 u_phi[N_JETS];    // (phi1 high, phi2 high, phi1 low, phi2 low)
uniform float u_e_mode[N_JETS];  // 0: Q = t1 t2; +-1: Q = mode (t1^2 + t2^2)
void two_sum(float x, float y, out float s, out float err) {
    precise float ss = x + y;
    precise float bb = ss - x;
    precise float ee = (x - (ss - bb)) + (y - bb);
    s = ss; err = ee;
}
float line_distance(vec2 hh, vec2 hl, vec2 lo, float phi, float phi_lo, vec2 J) {
    precise float px_ = hh.x * J.x;       // exact
    precise float py_ = hh.y * J.y;       // exact
    float s1, e1, s2, e2;
    two_sum(px_, py_, s1, e1);
    two_sum(s1, phi, s2, e2);
    precise float rest = (e1 + e2) + ((hl.x * J.x + hl.y * J.y) + (dot(lo, J) + phi_lo));
    precise float t = s2 + rest;
    return t;
}
// The discriminant e of this fragment's ray for cone k.
float outline_e(vec2 px, float inv_norm2, int k) {
    vec2 J = px - u_ref_px;               // exact: integers
    vec4 hh = u_L_hh[k], hl = u_L_hl[k], lo = u_L_lo[k], phi = u_phi[k];
    float t1 = line_distance(hh.xy, hl.xy, lo.xy, phi.x, phi.z, J);
    float t2 = line_distance(hh.zw, hl.zw, lo.zw, phi.y, phi.w, J);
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
    # The symmetric 2 × 2 eigenproblem in closed form (np.linalg.eigh's overhead is most
    # of a frame's jet set-up): λ = m ± r, the larger one's vector at angle ψ.
    h11, h12, h22 = float(H[0, 0]), float(H[0, 1]), float(H[1, 1])
    mid, r = 0.5 * (h11 + h22), math.hypot(0.5 * (h11 - h22), h12)
    lam = (mid - r, mid + r)
    psi = 0.5 * math.atan2(2.0 * h12, h11 - h22)
    u = np.array([math.cos(psi), math.sin(psi)])
    v = np.array([-u[1], u[0]])
    if lam[1] > 0.0 > lam[0]:
        r1, r2 = math.sqrt(lam[1]), math.sqrt(-lam[0])
        return r1 * u + r2 * v, r1 * u - r2 * v, 0.0
    sign = 1.0 if lam[1] > 0.0 else -1.0
    return math.sqrt(abs(lam[1])) * u, math.sqrt(abs(lam[0])) * v, sign


def reference_px(width: int, height: int) -> tuple[tuple[float, float], int]:
    """The integer reference pixel (the image's centre) and the bits of |px − P|."""
    ref = (float(width // 2), float(height // 2))
    span = max(width - ref[0], ref[0], height - ref[1], ref[1]) + 1.0
    return ref, max(1, math.ceil(math.log2(span)))


def cut(x: F64, bits: int) -> F64:
    """x rounded to ``bits`` significant bits (float64, exact arithmetic)."""
    m, e = np.frexp(np.asarray(x, dtype=np.float64))
    return np.ldexp(np.round(m * 2.0 ** bits), e - bits)


def outline_uniforms(g: FrameGeometry, cones: list[int]) -> dict[str, np.ndarray | float | tuple]:
    """The ``OUTLINE_GLSL`` uniforms of the jets ``cones`` for frame ``g`` (projected):
    float32 arrays in the shader's layout, and the scalars ``u_e_scale``, ``u_ref_px``."""
    ref, j_bits = reference_px(g.width_px, g.height_px)
    bits = 24 - j_bits
    if bits < 2:
        raise ValueError("image too large for the exact outline products")
    rows: dict[str, list[np.ndarray]] = {n: [] for n in ("u_L_hh", "u_L_hl", "u_L_lo",
                                                         "u_phi", "u_e_mode")}
    off = (np.asarray(ref) - np.asarray(g.px_n_int)) - np.asarray(g.px_n_frac)
    for k in cones:
        L1, L2, mode = outline_form(g, k)
        L = np.concatenate([L1, L2])
        hh = cut(L, bits)
        hl = cut(L - hh, bits)
        phi = np.array([L1 @ off, L2 @ off])
        phi_hi = phi.astype(np.float32)
        phi_lo = (phi - phi_hi.astype(np.float64)).astype(np.float32)
        rows["u_L_hh"].append(hh.astype(np.float32))
        rows["u_L_hl"].append(hl.astype(np.float32))
        rows["u_L_lo"].append((L - hh - hl).astype(np.float32))
        rows["u_phi"].append(np.concatenate([phi_hi, phi_lo]))
        rows["u_e_mode"].append(np.array([mode], dtype=np.float32))
    out: dict[str, np.ndarray | float | tuple] = {
        n: np.concatenate(v).astype(np.float32) for n, v in rows.items()}
    nz = float(g.n_C_km[2])
    out["u_e_scale"] = nz * nz
    out["u_ref_px"] = ref
    return out
