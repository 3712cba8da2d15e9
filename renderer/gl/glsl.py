"""GLSL source shared by the GL passes: float32 atan, the stable column integrals, phase, erf.

The expressions are ports of :mod:`renderer.coma_integral` (same branches, same stable
forms) to float32. ``atan`` is hand-written (Cephes ``atanf``, S. L. Moshier) because Mesa
llvmpipe's built-in is ~2e-5 relative off, which alone would use up the 1e-5 error
budget. ``erfc`` is the Chebyshev fit of Numerical Recipes (Press et al. 2007, §6.2.2,
fractional error < 1.2e-7), because GLSL has no erf.

Assumptions and limitations: IEEE float32 with infinities (Mesa and NVIDIA both keep
them); ``+inf`` marks an unbounded ray end.
"""

from __future__ import annotations

__all__ = ["COMMON", "COLUMN", "PHASE", "ERF", "RAY", "NUCLEUS_RAY"]

COMMON = """
const float PI = 3.14159265358979;
const float HALF_PI = 1.57079632679490;
const float QUARTER_PI = 0.785398163397448;
float f_inf() { return uintBitsToFloat(0x7f800000u); }

// Cephes atanf polynomial on |x| <= tan(pi/8): atan(x) = x + x^3 P(x^2).
float atan_poly_over_x(float x) {
    float z = x * x;
    return 1.0 + (((8.05374449538e-2 * z - 1.38776856032e-1) * z + 1.99777106478e-1) * z
                  - 3.33329491539e-1) * z;
}
float atan_c(float x) {
    float ax = abs(x);
    float y = 0.0;
    float t = ax;
    if (ax > 2.414213562373095) { y = HALF_PI; t = -1.0 / ax; }
    else if (ax > 0.4142135623730950) { y = QUARTER_PI; t = (ax - 1.0) / (ax + 1.0); }
    y += t * atan_poly_over_x(t);
    return x < 0.0 ? -y : y;
}
// atan(y/x) for y >= 0, x > 0, with one division: Cephes's range reduction applied to
// the pair (y, x), so (y/x - 1)/(y/x + 1) becomes (y - x)/(y + x).
float atan_ratio(float y, float x) {
    float base = 0.0;
    float num = y;
    float den = x;
    if (y > 2.414213562373095 * x) { base = HALF_PI; num = -x; den = y; }
    else if (y > 0.4142135623730950 * x) { base = QUARTER_PI; num = y - x; den = y + x; }
    float t = num / den;
    return base + t * atan_poly_over_x(t);
}
// atan2 for y >= 0 (every caller has a non-negative numerator).
float atan2_c(float y, float x) {
    if (x > 0.0) return atan_ratio(y, x);
    if (x < 0.0) return PI - atan_ratio(y, -x);
    return HALF_PI;
}
// atan(z)/z for 0 <= z <= 1, no 0/0 at z = 0.
float atan_over_z(float z) {
    if (z <= 0.4142135623730950) return atan_poly_over_x(z);
    float t = (z - 1.0) / (z + 1.0);
    return (QUARTER_PI + t * atan_poly_over_x(t)) / z;
}
"""

COLUMN = """
// Ports of renderer.coma_integral (same branches, same stable forms), split by segment
// kind so that a frame's fragments take one coherent path: llvmpipe skips an if-block
// whose lanes are all off, but runs both sides of a divergent one. Every reciprocal is
// formed once and multiplied (a division costs several multiplies on llvmpipe).
// inv_b = 1/b, or 1 where b = 0 (as b_pos in the float64 form).

// I0 of a finite segment [xa, xb], xb > xa, of length D (given, where the caller has
// it more accurately than xb - xa).
float i0_fin_D(float b, float inv_b, float xa, float xb, float D) {
    float den = b * b + xa * xb;
    if (den > 0.0) {
        float q = 1.0 / den;
        float z = b * D * q;
        if (z <= 1.0) return D * q * atan_over_z(z);
    }
    return atan2_c(b * D, den) * inv_b;
}
float i0_fin(float b, float inv_b, float xa, float xb) {
    return i0_fin_D(b, inv_b, xa, xb, xb - xa);
}
// I0 of [xa, +inf).
float i0_inf(float b, float inv_b, float xa) {
    if (xa > 0.0) {
        float inv_xa = 1.0 / xa;
        float z = b * inv_xa;
        if (z <= 0.4142135623730950) return atan_poly_over_x(z) * inv_xa;
        return atan_ratio(b, xa) * inv_b;   // b is not small against xa here
    }
    if (xa < 0.0) return (PI - atan_ratio(b, -xa)) * inv_b;
    return HALF_PI * inv_b;
}
vec3 i12(float b, float i0, float gxr, float inv_r, float inv_r2, float x_r2, float g, float dl) {
    float i1 = gxr - dl * inv_r;
    float g2 = g * g;
    float d2 = dl * dl;
    float i2 = 0.5 * (g2 + d2) * i0 + 0.5 * (g2 - d2) * x_r2 - g * dl * b * inv_r2;
    return vec3(i0, i1, i2);
}
// I0, I1, I2 of [xa, xb], finite, xb > xa.
vec3 column_fin(float b, float inv_b, float xa, float xb, float g, float dl) {
    float D = xb - xa;
    float S = xb + xa;
    float b2 = b * b;
    float ra = sqrt(xa * xa + b2);
    float rb = sqrt(xb * xb + b2);
    float i0 = i0_fin(b, inv_b, xa, xb);
    float inv_rr = 1.0 / (ra * rb);
    float gxr;
    if (xa * xb > 0.0) gxr = g * b * D * S * inv_rr / (xb * ra + xa * rb);
    else gxr = g * (xb * ra - xa * rb) * inv_rr * inv_b;
    float DS = D * S * inv_rr;
    float inv_r = -DS / (ra + rb);
    float inv_r2 = -DS * inv_rr;
    float x_r2 = D * (b2 - xa * xb) * inv_rr * inv_rr;
    return i12(b, i0, gxr, inv_r, inv_r2, x_r2, g, dl);
}
// I0, I1, I2 of [xa, +inf).
vec3 column_inf(float b, float inv_b, float xa, float g, float dl) {
    float ra = sqrt(xa * xa + b * b);
    float inv_ra = 1.0 / ra;
    float i0 = i0_inf(b, inv_b, xa);
    float gxr;
    if (xa > 0.0) gxr = g * b * inv_ra / (ra + xa);
    else gxr = g * (1.0 - xa * inv_ra) * inv_b;
    float inv_r2 = -inv_ra * inv_ra;
    return i12(b, i0, gxr, -inv_ra, inv_r2, xa * inv_r2, g, dl);
}
// Adds one segment [a, z] (z may be +inf; empty when z <= a) to I.
void add_segment(inout vec3 I, float b, float inv_b, float a, float z, float g, float dl) {
    if (z > a) {
        if (isinf(z)) I += column_inf(b, inv_b, a, g, dl);
        else I += column_fin(b, inv_b, a, z, g, dl);
    }
}
"""

PHASE = """
uniform vec2 u_log_phase[181];  // ln Phi at 0..180 deg and its step to the next (a uniform
                                 // array: llvmpipe gathers it faster than a texel fetch)
uniform int u_phase_kind;        // 0 Halley-Marcus table, 1 Henyey-Greenstein
uniform float u_hg_g;
// Phase angle between the Sun direction s and the direction to the observer -d, stable
// near 0 and pi (atan2 of |d x s| and -d.s, not acos).
float phase_angle(vec3 d, vec3 s) {
    vec3 c = cross(d, s);
    return atan2_c(sqrt(dot(c, c)), -dot(d, s));
}
// P(theta)/P(pi) = ((1+g)^2 / q)^{3/2}, with -cos(alpha) = d.s for unit d, s.
float henyey_greenstein(float ct) {
    float g = u_hg_g;
    float q = 1.0 + g * g - 2.0 * g * ct;
    float r = (1.0 + g) * (1.0 + g) / q;
    return r * sqrt(r);
}
float halley_marcus(float alpha) {
    float deg = clamp(alpha * (180.0 / PI), 0.0, 180.0);
    int i = min(int(floor(deg)), 179);
    vec2 l = u_log_phase[i];
    return exp(l.x + (deg - float(i)) * l.y);
}
float phase_function(float alpha) {
    if (u_phase_kind == 1) return henyey_greenstein(-cos(alpha));
    return halley_marcus(alpha);
}
// Phi along the unit ray d: Henyey-Greenstein needs no angle at all.
float phase_along(vec3 d, vec3 s) {
    if (u_phase_kind == 1) return henyey_greenstein(dot(d, s));
    return halley_marcus(phase_angle(d, s));
}
"""

ERF = """
// erfc(x) (Numerical Recipes erfcc, fractional error < 1.2e-7 for all x).
float erfc_nr(float x) {
    float z = abs(x);
    float t = 1.0 / (1.0 + 0.5 * z);
    float r = t * exp(-z * z - 1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (0.09678418
        + t * (-0.18628806 + t * (0.27886807 + t * (-1.13520398 + t * (1.48851587
        + t * (-0.82215223 + t * 0.17087277)))))))));
    return x >= 0.0 ? r : 2.0 - r;
}
// P(lo < X < hi) for a standard normal X, without cancelling two CDFs near 1.
float normal_mass(float lo, float hi) {
    const float k = 0.70710678118655;
    if (lo >= 0.0) return 0.5 * (erfc_nr(lo * k) - erfc_nr(hi * k));
    if (hi <= 0.0) return 0.5 * (erfc_nr(-hi * k) - erfc_nr(-lo * k));
    return 1.0 - 0.5 * (erfc_nr(-lo * k) + erfc_nr(hi * k));
}
"""

RAY = """
// Per-pixel ray in the camera frame C from the pixel centre (OpenCV convention: the GL
// window's row j is image row j, pixel centres at integers).
uniform vec2 u_c;      // principal point [px]
uniform vec2 u_f;      // fx, fy [px]
uniform vec2 u_inv_f;  // 1/fx, 1/fy (a multiply per pixel instead of a division)
vec2 pixel_coords() { return gl_FragCoord.xy - 0.5; }
vec3 ray_uv1(vec2 px) { return vec3((px - u_c) * u_inv_f, 1.0); }
"""

NUCLEUS_RAY = """
// The frame's nucleus (float64-prepared, renderer.gl.view) and a pixel ray's geometry
// relative to it. Needs RAY.
uniform vec3 u_n;        // nucleus relative to the camera, C [km]
uniform vec3 u_s;        // nucleus -> Sun, C
uniform int u_projected; // 1: the nucleus is in front, its projection u_uv_n, u_px_* exact
uniform vec2 u_uv_n;
uniform vec2 u_px_int;
uniform vec2 u_px_frac;
// c = n x d and t0 = o.d (o = -n) for the ray w = ray_uv1(px), d = w * inv_norm: with the
// nucleus projected, c from the pixel offset to its image (no cancellation of two ~|n|
// products), as renderer.gl.view derives.
void nucleus_ray(vec2 px, vec3 w, float inv_norm, vec3 d, out vec3 c, out float t0) {
    if (u_projected == 1) {
        vec2 duv = ((px - u_px_int) - u_px_frac) * u_inv_f;
        c = u_n.z * vec3(-duv.y, duv.x, u_uv_n.x * duv.y - u_uv_n.y * duv.x) * inv_norm;
        t0 = -u_n.z * (u_uv_n.x * w.x + u_uv_n.y * w.y + 1.0) * inv_norm;
    } else {
        c = cross(u_n, d);
        t0 = -dot(u_n, d);
    }
}
"""
