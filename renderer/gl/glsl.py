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

__all__ = ["COMMON", "COLUMN", "PHASE", "ERF", "RAY"]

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
// atan2 for y >= 0 (every caller has a non-negative numerator).
float atan2_c(float y, float x) {
    if (x > 0.0) return atan_c(y / x);
    if (x < 0.0) return PI - atan_c(y / -x);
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
// I0, I1, I2 of one segment [xa, xb] (xb may be +inf); port of renderer.coma_integral.
vec3 column_integrals(float b, float xa, float xb, float g, float dl) {
    if (!(xb > xa)) return vec3(0.0);
    float b_pos = b > 0.0 ? b : 1.0;
    float i0, gxr, inv_r, inv_r2, x_r2;
    float ra = sqrt(xa * xa + b * b);
    if (isinf(xb)) {
        bool xa_pos = xa > 0.0;
        if (xa_pos && b <= xa) i0 = atan_over_z(b / xa) / xa;
        else i0 = atan2_c(b, xa) / b_pos;
        if (xa_pos) gxr = g * b / ((ra + xa) * ra);
        else gxr = g * (1.0 - xa / ra) / b_pos;
        inv_r = -1.0 / ra;
        inv_r2 = -1.0 / (ra * ra);
        x_r2 = -xa / (ra * ra);
    } else {
        float D = xb - xa;
        float S = xb + xa;
        float rb = sqrt(xb * xb + b * b);
        float b2 = b * b;
        float den = b2 + xa * xb;
        float z = den > 0.0 ? b * D / den : 2.0;
        if (den > 0.0 && z <= 1.0) i0 = D / den * atan_over_z(z);
        else i0 = atan2_c(b * D, den) / b_pos;
        if (xa * xb > 0.0) gxr = g * b * D * S / ((xb * ra + xa * rb) * ra * rb);
        else gxr = g * (xb / rb - xa / ra) / b_pos;
        inv_r = -D * S / ((ra + rb) * ra * rb);
        float rr = ra * rb;
        float ra2rb2 = rr * rr;
        inv_r2 = -D * S / ra2rb2;
        x_r2 = D * (b2 - xa * xb) / ra2rb2;
    }
    float i1 = gxr - dl * inv_r;
    float g2 = g * g;
    float d2 = dl * dl;
    float i2 = 0.5 * (g2 + d2) * i0 + 0.5 * (g2 - d2) * x_r2 - g * dl * b * inv_r2;
    return vec3(i0, i1, i2);
}
"""

PHASE = """
uniform sampler2D u_log_phase;   // 181 x 1, ln Phi at 0..180 deg (Halley-Marcus)
uniform int u_phase_kind;        // 0 Halley-Marcus table, 1 Henyey-Greenstein
uniform float u_hg_g;
// Phase angle between the Sun direction s and the direction to the observer -d, stable
// near 0 and pi (atan2 of |d x s| and -d.s, not acos).
float phase_angle(vec3 d, vec3 s) {
    vec3 c = cross(d, s);
    return atan2_c(sqrt(dot(c, c)), -dot(d, s));
}
float phase_function(float alpha) {
    if (u_phase_kind == 1) {
        float g = u_hg_g;
        float ct = -cos(alpha);
        float q = 1.0 + g * g - 2.0 * g * ct;
        float qb = (1.0 + g) * (1.0 + g);
        // P(theta)/P(pi) = ((1+g)^2 / q)^{3/2}
        float r = qb / q;
        return r * sqrt(r);
    }
    float deg = clamp(alpha * (180.0 / PI), 0.0, 180.0);
    int i = min(int(floor(deg)), 179);
    float f = deg - float(i);
    float l0 = texelFetch(u_log_phase, ivec2(i, 0), 0).r;
    float l1 = texelFetch(u_log_phase, ivec2(i + 1, 0), 0).r;
    return exp(l0 + f * (l1 - l0));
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
vec2 pixel_coords() { return gl_FragCoord.xy - 0.5; }
vec3 ray_uv1(vec2 px) { return vec3((px - u_c) / u_f, 1.0); }
"""
