"""The coma pass: the closed-form column integral per pixel, in a fragment shader.

Each fragment rebuilds its ray from the pixel centre and the float64-prepared frame
geometry (:mod:`renderer.gl.view`), cuts it into the lit, unoccluded segments exactly as
:func:`renderer.ray_segments.coma_segments` does (R_max, inner sphere, nucleus surface
from the nucleus pass, optional shadow cylinder), sums the stable closed form of every
segment (:mod:`renderer.gl.glsl`) and adds the nucleus pass's radiance. The multi-bin sum
collapses exactly onto three weights W0..W2 (:func:`renderer.coma_model.bin_weights`)
because I0, I1, I2 do not depend on the bin, so any number of bins costs one evaluation.

Jets (:mod:`renderer.jets`) add strength · W0 · I0 over each segment's parts inside each
cone. A pixel pays only for the cones whose image can reach it: each cone's footprint is
proven on the CPU (:mod:`renderer.gl.jet_footprint`), the image is cut into the regions
of each set of footprints (:mod:`renderer.gl.jet_regions`) and every region is drawn
with the variant carrying exactly its cones (most of a frame carries none). With the
nucleus projected the cone's discriminant is formed in float32 stably at the cone's
apparent edge (:mod:`renderer.gl.jet_outline`); otherwise the cones are redone in float64
near their edges. At a reduced coma rate the jets are added exactly, one additive pass
per cone over its footprint; with the tail they stay inside the one coma pass (the clamp
at ≥ 0 takes the sum).

The dust tail (``effects.tail``, :mod:`renderer.gl.tail_layer`) is added to the coma's
column in the ``TAIL`` variant, the sum clamped at ≥ 0 as in the float64 reference.

One program per frame case (outer radius or not, surface stop or not, shadow, jet count,
tail), compiled on first use: llvmpipe (Mesa 22.3, measured) runs the body of every
``if`` for every SIMD lane, taken or not (it only masks), so each case's shader carries
only its own code, and within a shader selects beat branches.

Assumptions and limitations: float32 except the cone geometry of frames whose nucleus is
not projected (measured ≤ 1e-5 relative against the float64 reference over the hard-case
suite, tests/test_gl_coma.py and tests/test_gl_jets.py); the shadow is that of the inner
sphere, as in the reference; at most ``MAX_JETS`` jets; fp64 in GLSL is core since 4.0 but
slow on consumer GPUs (only those jets use it).
"""

from __future__ import annotations

import math

import moderngl
import numpy as np

from renderer.gl.coma_reduced import (
    CELLS_VS,
    HALF_STEP,
    ReducedTargets,
    cells_fragment_shader,
    interp_fragment_shader,
    worth_it,
    zone_uniforms,
)
from renderer.gl.glsl import COLUMN, COMMON, NUCLEUS_RAY, PHASE, RAY
from renderer.gl.jet_footprint import cone_footprint_px
from renderer.gl.jet_outline import OUTLINE_GLSL, outline_uniforms
from renderer.gl.jet_regions import regions
from renderer.gl.tail_layer import TAIL_GLSL, TailLayer
from renderer.gl.view import FrameGeometry
from renderer.phase import halley_marcus_table
from renderer.scene import PhaseFunctionSpec

__all__ = ["ComaPass", "FULLSCREEN_VS", "MAX_JETS", "coma_fragment_shader"]

MAX_JETS = 8
_LATTICE_UNIT, _CELLS_UNIT = 5, 6  # texture units of the reduced-rate samples
INNER_RECT_MAX_FRACTION = 0.1  # of the image: larger, the one-segment variant is not used
_POLY_VBO_BYTES = 1 << 20  # the jets' footprint / region triangles: 131 072 vertices

FULLSCREEN_VS = """
#version 430
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
"""

# The jet pass's footprint polygons, given in pixel coordinates (centres at integers).
JET_VS = """
#version 430
in vec2 in_px;
uniform vec2 u_image_size;
void main() {
    gl_Position = vec4((in_px + 0.5) / u_image_size * 2.0 - 1.0, 0.0, 1.0);
}
"""

RAY_GEOMETRY = """
// t0 = o.d, b = |o x d| (and 1/b, 1 where b = 0), gamma = q^.s, delta = d.s, unit d.
// q: the closest-approach point relative to the nucleus, C [km]; c = n x d (|c| = b).
void ray_geometry(vec2 px, out vec3 d, out float t0, out float b, out float inv_b, out float g,
                  out float dl, out vec3 q, out vec3 c) {
    vec3 w = ray_uv1(px);
    float inv_norm = inversesqrt(dot(w, w));
    d = w * inv_norm;
    nucleus_ray(px, w, inv_norm, d, c, t0);
    b = sqrt(dot(c, c));
    inv_b = b > 0.0 ? 1.0 / b : 1.0;
    q = cross(c, d);
    g = b > 0.0 ? dot(q, u_s) * inv_b : 0.0;
    dl = dot(d, u_s);
}
"""


_CONE_TEMPLATE = r"""
// Port of renderer.jets.cone_intervals: (lo1, hi1, lo2, hi2), empty as hi <= lo.
// kappa = (n x d).a: the discriminant (B^2 - AC)/c^2 = al^2 + b^2 A is, with the axis
// in the ray's frame (d, q^, n x d / b), b^2 (s^2 - tau^2), tau = kappa/b: a product of
// differences, not a cancelling sum. One body, instantiated in float and in double;
// cone_intervals_e takes e formed elsewhere (renderer.gl.jet_outline).
V4 cone_intervals_e(T b, T al, T be, T e, V2 cs) {
    T INF = T(f_inf());
    T c = cs.x;
    V4 iv = V4(INF, -INF, INF, -INF);
    T A = (be - c) * (be + c);
    T B = al * be;
    T C = (al - c * b) * (al + c * b);
    T sq = c * sqrt(max(e, T(0)));
    T qq = -(B + (B >= T(0) ? sq : -sq));
    if (qq == T(0)) {
        if (C > T(0) || (C == T(0) && A >= T(0))) iv = V4(-INF, INF, INF, -INF);
    } else {
        T r1 = A != T(0) ? qq / A : (qq < T(0) ? -INF : INF);
#ifdef STABLE_E
        // Near the edge C / qq would bring back B^2 - AC (C = (B^2 - c^2 e)/A), the
        // cancellation the stable e avoids: there the other root comes from e itself.
        // (One division either way: llvmpipe evaluates both sides of a branch.)
        T sb = cs.y * b;
        bool edge = e <= T(TANGENT_FRACTION) * sb * sb && A != T(0);
        T r2 = (edge ? (B >= T(0) ? sq - B : -B - sq) : C) / (edge ? A : qq);
#else
        T r2 = C / qq;
#endif
        T lo = min(r1, r2), hi = max(r1, r2);
        bool real = e > T(0);
        if (A >= T(0)) iv = real ? V4(-INF, lo, hi, INF) : V4(-INF, INF, INF, -INF);
        else if (real) iv = V4(lo, hi, INF, -INF);
    }
    // The forward nappe: al + be x >= 0.
    T h_lo = -INF, h_hi = INF;
    T x_h = -al / (be != T(0) ? be : T(1));   // one division for both sides
    if (be > T(0)) h_lo = x_h;
    else if (be < T(0)) h_hi = x_h;
    else if (!(al > T(0))) h_lo = INF;
    iv.x = max(iv.x, h_lo); iv.y = min(iv.y, h_hi);
    iv.z = max(iv.z, h_lo); iv.w = min(iv.w, h_hi);
    return iv;
}
V4 cone_intervals(T b, T al, T be, T kappa, V2 cs) {
    T sb = cs.y * b;
    return cone_intervals_e(b, al, be, (sb - kappa) * (sb + kappa), cs);
}
"""


def _cone_glsl(t: str, v2: str, v4: str) -> str:
    return (_CONE_TEMPLATE.replace("V4", v4).replace("V2", v2)
            .replace("T(", t + "(").replace("T ", t + " "))


CONE_GLSL = _cone_glsl("float", "vec2", "vec4") + _cone_glsl("double", "dvec2", "dvec4")

COMA_MAIN = """
uniform float u_R_in;
uniform float u_R_max;
uniform vec3 u_w;           // W0..W2 * E_sun/pi
uniform sampler2D u_geom;   // (x_hit [km], s_hit [km], hit, nucleus radiance)
#ifdef JET_PASS
uniform ivec4 u_box;        // where u_geom holds this frame
#endif
out vec4 frag;

#ifdef LATTICE
uniform float u_step;       // the lattice's spacing [px]: fragment (i, j) is pixel (i, j)·step
vec2 frag_px() { return (gl_FragCoord.xy - 0.5) * u_step; }
#else
vec2 frag_px() { return pixel_coords(); }
#endif

#ifdef SHADOW
// Port of renderer.ray_segments._shadow_interval.
bool shadow_interval(float b, float g, float dl, out float lo, out float hi) {
    float R = u_R_in;
    float beta = b * g;
    float A = max(1.0 - dl * dl, 0.0);
    float B = -2.0 * beta * dl;
    float C = b * b * (1.0 - g * g) - R * R;
    float INF = f_inf();
    float lo_c, hi_c;
    bool has_c;
    if (A < 1e-7) {
        has_c = C < 0.0; lo_c = -INF; hi_c = INF;
    } else {
        float disc = B * B - 4.0 * A * C;
        has_c = disc > 0.0;
        float sq = sqrt(max(disc, 0.0));
        float qq = -0.5 * (B + (B >= 0.0 ? sq : -sq));
        float r1 = qq / A;
        float r2 = C / qq;
        lo_c = min(r1, r2); hi_c = max(r1, r2);
    }
    if (!has_c) return false;
    float lo_h = -INF, hi_h = INF;
    if (dl > 0.0) hi_h = -beta / dl;
    else if (dl < 0.0) lo_h = -beta / dl;
    else if (beta >= 0.0) return false;
    lo = max(lo_c, lo_h); hi = min(hi_c, hi_h);
    return hi > lo;
}
#endif

#ifdef JETS
// Where a ray grazes a cone's wall the inside sliver's length goes as the square root of
// the discriminant, so float32 pixel rays (1e-7) would move it by ~3e-4 of itself and the
// frame off by up to 1e-4: there the cone geometry is redone in float64 (GLSL 4 doubles;
// only + - * / sqrt). Doubles cost llvmpipe ~10x, so only those rays pay.
uniform dvec3 u_n_d;               // as u_n, u_c, u_inv_f, u_uv_n, u_px: float64
uniform dvec2 u_c_d;
uniform dvec2 u_inv_f_d;
uniform dvec2 u_uv_n_d;
uniform dvec2 u_px_n_d;            // the nucleus's projected pixel
uniform dvec3 u_jet_axis[N_JETS];  // cone axes, C
uniform dvec2 u_jet_cs[N_JETS];    // cos, sin of the half-angles
uniform vec3 u_jet_axis_f[N_JETS]; // the same in float32 (no per-pixel conversion)
uniform vec2 u_jet_cs_f[N_JETS];
uniform float u_jet_w;             // strength * W0 * E_sun/pi
vec4 g_cone[N_JETS];               // this ray's two x-intervals inside each cone
float g_jet_i0 = 0.0;

// As ray_geometry, in float64: unit d, q (closest approach), c = n x d, b = |c|.
void ray_geometry_d(vec2 px, out dvec3 d, out dvec3 q, out dvec3 c, out double b) {
    dvec2 p = dvec2(px);
    dvec3 w = dvec3((p - u_c_d) * u_inv_f_d, 1.0lf);
    double inv_norm = 1.0lf / sqrt(dot(w, w));
    d = w * inv_norm;
    if (u_projected == 1) {
        dvec2 duv = (p - u_px_n_d) * u_inv_f_d;
        c = u_n_d.z * dvec3(-duv.y, duv.x, u_uv_n_d.x * duv.y - u_uv_n_d.y * duv.x) * inv_norm;
    } else {
        c = cross(u_n_d, d);
    }
    b = sqrt(dot(c, c));
    q = cross(c, d);
}

// The band near a cone's apparent edge: e < TANGENT_FRACTION (s b)^2 (see below).
const float TANGENT_FRACTION = 0.1;
CONE_GLSL
#ifdef STABLE_E
OUTLINE_GLSL
// With the nucleus projected: e stable at the cone's edge in float32
// (renderer.gl.jet_outline), so no ray needs the float64 redo.
void jet_setup(vec2 px, float b, vec3 d, vec3 q, vec3 c) {
    vec3 w = ray_uv1(px);
    float inv_norm2 = 1.0 / dot(w, w);
    for (int k = 0; k < N_JETS; ++k) {
        vec3 ax = u_jet_axis_f[k];
        vec2 cs = u_jet_cs_f[k];
        float e = outline_e(px, inv_norm2, k);
        float be = dot(d, ax);
        if (e < 0.0 && (be - cs.x) * (be + cs.x) < 0.0) {
            g_cone[k] = vec4(f_inf(), -f_inf(), f_inf(), -f_inf());  // misses the cone
        } else {
            g_cone[k] = cone_intervals_e(b, dot(q, ax), be, e, cs);
        }
    }
}
#else
// Near a cone's apparent edge (e < TANGENT_FRACTION (s b)^2) the interval ends go as
// sqrt(e) and float32 would cost up to 1e-4; there the cone is redone in float64.
void jet_setup(vec2 px, float b, vec3 d, vec3 q, vec3 c) {
    bool redo = false;
    bool need[N_JETS];
    for (int k = 0; k < N_JETS; ++k) {
        vec3 ax = u_jet_axis_f[k];
        vec2 cs = u_jet_cs_f[k];
        float kappa = dot(c, ax);
        float sb = cs.y * b;
        float e = (sb - kappa) * (sb + kappa);
        need[k] = abs(e) <= TANGENT_FRACTION * sb * sb;
        redo = redo || need[k];
        float be = dot(d, ax);
        if (!need[k] && e < 0.0 && (be - cs.x) * (be + cs.x) < 0.0) {
            // A < 0 and no real roots: this ray misses the cone (most rays, for a jet).
            g_cone[k] = vec4(f_inf(), -f_inf(), f_inf(), -f_inf());
        } else {
            g_cone[k] = cone_intervals(b, dot(q, ax), be, kappa, cs);
        }
    }
    if (redo) {
        dvec3 dd, qd, cd; double bd;
        ray_geometry_d(px, dd, qd, cd, bd);
        for (int k = 0; k < N_JETS; ++k) {
            if (!need[k]) continue;
            dvec3 ax = u_jet_axis[k];
            g_cone[k] = vec4(cone_intervals(bd, dot(qd, ax), dot(dd, ax), dot(cd, ax),
                                            u_jet_cs[k]));
        }
    }
}
#endif
void add_i0(float b, float inv_b, float a, float z) {
    if (z > a) {
        if (isinf(z)) g_jet_i0 += i0_inf(b, inv_b, a);
        else g_jet_i0 += i0_fin(b, inv_b, a, z);
    }
}
#ifdef STABLE_E
// atan2(y, x) for y >= 0 with Cephes's reduction (as atan_ratio) by selects, not branches:
// a cone's rays scatter over every case within one SIMD group, and llvmpipe would run
// every branch any lane takes.
float atan2_sel(float y, float x) {
    float ax = abs(x);
    bool big = y > 2.414213562373095 * ax;
    bool mid = y > 0.4142135623730950 * ax;
    float num = big ? -ax : (mid ? y - ax : y);
    float den = big ? y : (mid ? y + ax : ax);
    float t = num / den;
    float r = (big ? HALF_PI : (mid ? QUARTER_PI : 0.0)) + t * atan_poly_over_x(t);
    return x < 0.0 ? PI - r : r;
}
// I0 of [a, z] (z may be +inf), z > a: atan2(b D, b^2 + a z) / b, the form of i0_fin's
// wide branch (its small-angle branch is the same angle: atan_ratio is relative-accurate
// as the angle goes to 0), and atan2(b, a) / b for z = inf; b = 0 in closed form.
void add_jet_i0(float b, float inv_b, float a, float z) {
    if (z > a) {
        bool open = isinf(z);
        float D = z - a;
        float x = open ? a : b * b + a * z;
        float ang = atan2_sel(open ? b : b * D, x);
        // b = 0: 1/a open, D/(a z) finite (x = a z); one division for both.
        g_jet_i0 += b > 0.0 ? ang * inv_b : (open ? 1.0 : D) / x;
    }
}
#endif
#endif

// One segment [a, z]: the ambient column, and with jets the parts inside each cone (the
// jet pass: those parts only).
void add_piece(inout vec3 I, float b, float inv_b, float a, float z, float g, float dl) {
#ifndef JET_PASS
    add_segment(I, b, inv_b, a, z, g, dl);
#endif
#ifdef STABLE_E
    // The one-sided cone is convex: a ray meets it in one interval, so at most one of the
    // two is non-empty (llvmpipe runs an if's body for every lane: one I0, not two).
    for (int k = 0; k < N_JETS; ++k) {
        vec4 iv = g_cone[k];
        // The longer of the two: where float32 leaves both non-empty, the other is a
        // sliver of ~1e-7 of its distance (I0 ~1e-7 / b, below 1e-8 of the column).
        if (!(iv.y - iv.x >= iv.w - iv.z)) iv = iv.zwxy;
        add_jet_i0(b, inv_b, max(a, iv.x), min(z, iv.y));
    }
#elif defined(JETS)
    if (z > a) {
        for (int k = 0; k < N_JETS; ++k) {
            vec4 iv = g_cone[k];
            add_i0(b, inv_b, max(a, iv.x), min(z, iv.y));
            add_i0(b, inv_b, max(a, iv.z), min(z, iv.w));
        }
    }
#endif
}

// One lit segment [a, z] of the ray: minus the shadow's (c1, c2) when that is on.
void add_lit(inout vec3 I, float b, float inv_b, float a, float z, float g, float dl,
             bool has_sh, float c1, float c2) {
#ifdef SHADOW
    if (has_sh) {
        add_piece(I, b, inv_b, a, min(z, c1), g, dl);
        add_piece(I, b, inv_b, max(a, c2), z, g, dl);
        return;
    }
#endif
    add_piece(I, b, inv_b, a, z, g, dl);
}

// The coma (and the nucleus light in geom.w) of this fragment, every pixel exact.
void coma_exact(vec4 geom) {
#ifdef COMA_OFF
#ifdef TAIL
    vec2 px_t = frag_px();
    vec3 w_t = ray_uv1(px_t);
    float tail = phase_along(w_t * inversesqrt(dot(w_t, w_t)), u_s) * u_tail_scale
                 * tail_column(px_t);
    frag = vec4(max(tail, 0.0) + geom.w, 0.0, 0.0, 0.0);
#else
    frag = vec4(geom.w, 0.0, 0.0, 0.0);
#endif
#else
    vec3 d, q, c; float t0, b, inv_b, g, dl;
    ray_geometry(frag_px(), d, t0, b, inv_b, g, dl, q, c);
#ifdef JETS
    jet_setup(frag_px(), b, d, q, c);
#endif
    float xa = t0, xz = f_inf();
#ifdef BOUNDED
    if (b < u_R_max) {
        float h = sqrt((u_R_max - b) * (u_R_max + b));
        xa = max(xa, -h); xz = h;
    } else { xa = 0.0; xz = 0.0; }
#endif
    bool has_sh = false;
    float c1 = 0.0, c2 = 0.0;
#ifdef SHADOW
    has_sh = shadow_interval(b, g, dl, c1, c2);
#endif
    vec3 I = vec3(0.0);
#ifdef USE_STOP
    if (geom.z > 0.5) xz = min(xz, geom.x);
#ifdef NO_INNER
    // No ray drawn here comes within R_in of the centre (ComaPass proves it per frame).
    add_lit(I, b, inv_b, xa, xz, g, dl, has_sh, c1, c2);
#else
    // Through the inner sphere: the parts before and after it; else one part (the second
    // empty). Selects, not an if/else: llvmpipe would run both sides' segments.
    bool through = b < u_R_in;
    float h_in = through ? sqrt((u_R_in - b) * (u_R_in + b)) : 0.0;
    add_lit(I, b, inv_b, xa, through ? min(xz, -h_in) : xz, g, dl, has_sh, c1, c2);
    add_lit(I, b, inv_b, through ? max(xa, h_in) : f_inf(), xz, g, dl, has_sh, c1, c2);
#endif
#else
    if (b < u_R_in) {
        float h_in = sqrt((u_R_in - b) * (u_R_in + b));
        if (t0 < -h_in) xz = min(xz, -h_in);
    }
    add_lit(I, b, inv_b, xa, xz, g, dl, has_sh, c1, c2);
#endif
#ifdef JET_PASS
    // Added to the jet-free coma already in the target (additive blending).
    frag = vec4(phase_along(d, u_s) * (u_jet_w * g_jet_i0), 0.0, 0.0, 0.0);
    return;
#endif
    float column = dot(u_w, I);
#ifdef JETS
    column += u_jet_w * g_jet_i0;
#endif
#ifdef TAIL
    // Coma + tail clamped at >= 0 (the tail is signed), before the nucleus's light.
    column += u_tail_scale * tail_column(frag_px());
    float rad = max(phase_along(d, u_s) * column, 0.0);
#else
    float rad = phase_along(d, u_s) * column;
#endif
    frag = vec4(rad + geom.w, 0.0, 0.0, 0.0);
#endif
}

void main() {
#ifdef JET_PASS
    // The nucleus pass's target holds this frame only inside u_box (x0, y0, x1, y1); the
    // jet pass needs it for the surface stop alone, and adds no nucleus light.
    vec4 geom = vec4(0.0);
#ifdef USE_STOP
    ivec2 ij = ivec2(gl_FragCoord.xy);
    if (all(greaterThanEqual(ij, u_box.xy)) && all(lessThan(ij, u_box.zw)))
        geom = texelFetch(u_geom, ij, 0);
#endif
#elif defined(NO_GEOM)
    vec4 geom = vec4(0.0);   // outside the nucleus's box: no surface, no nucleus light
#else
    vec4 geom = texelFetch(u_geom, ivec2(gl_FragCoord.xy), 0);
#endif
    coma_exact(geom);
}
"""


def coma_fragment_shader(
    bounded: bool,
    use_stop: bool,
    shadow: bool,
    coma_on: bool = True,
    n_jets: int = 0,
    geom: bool = True,
    tail: bool = False,
    rate: str = "pixel",
    stable_e: bool = False,
    no_inner: bool = False,
) -> str:
    """The coma pass's fragment shader specialised to one frame's case.

    Specialised by ``#define`` rather than by uniforms: llvmpipe runs every side of a
    branch that any lane of a SIMD group takes, and the untaken cases (outer radius,
    surface stop, shadow, jets, tail) cost nearly as much as the taken one; without the
    tail the shader is the tail-free one, token for token. ``rate``: "pixel" (every pixel
    exact), "lattice" (the exact samples of :mod:`renderer.gl.coma_reduced`, at a pixel
    spacing ``u_step``) or "reduced" (as "pixel", drawn only over the cells that failed
    their test: the vertex shader is coma_reduced's instanced cell quads), "jets": one
    cone's part alone (``n_jets`` 1), drawn additively over its footprint
    (:mod:`renderer.gl.jet_footprint`), or "regions": as "pixel", drawn over the
    triangles where exactly these ``n_jets`` cones' footprints overlap
    (:mod:`renderer.gl.jet_regions`; both with the vertex shader ``JET_VS``).
    ``stable_e``: the cones' discriminant from :mod:`renderer.gl.jet_outline` (the
    nucleus projected), no float64. ``no_inner``: with the surface stop, no ray of the
    draw passes within the inner sphere (``inner_sphere_outside``), so a ray is one
    segment, not two.
    """
    if rate not in ("pixel", "lattice", "reduced", "jets", "regions"):
        raise ValueError("rate must be 'pixel', 'lattice', 'reduced', 'jets' or 'regions', "
                         f"got {rate!r}")
    if rate == "jets" and (n_jets != 1 or tail or not coma_on):
        raise ValueError("the jet pass draws one cone of the coma, without the tail")
    if stable_e and (rate not in ("jets", "regions") or not n_jets):
        raise ValueError("the stable discriminant is for the jet and region passes' cones")
    if not 0 <= n_jets <= MAX_JETS:
        raise ValueError(f"the GL coma pass renders 0 to {MAX_JETS} jets, got {n_jets}")
    flags = {"STABLE_E": stable_e, "BOUNDED": bounded, "USE_STOP": use_stop, "SHADOW": shadow,
             "COMA_OFF": not coma_on, "JETS": n_jets > 0, "NO_GEOM": not geom, "TAIL": tail,
             "LATTICE": rate == "lattice", "JET_PASS": rate == "jets", "NO_INNER": no_inner}
    defines = "".join(f"#define {k}\n" for k, on in flags.items() if on)
    if n_jets:
        defines += f"#define N_JETS {n_jets}\n"
    main = COMA_MAIN.replace("CONE_GLSL\n", CONE_GLSL).replace("OUTLINE_GLSL\n", OUTLINE_GLSL)
    tail_src = TAIL_GLSL if tail else ""
    return ("#version 430\n" + defines + COMMON + COLUMN + PHASE + RAY + NUCLEUS_RAY + RAY_GEOMETRY
            + tail_src
            + main)


def _geometry_values(g: FrameGeometry) -> dict[str, object]:
    """The frame geometry's uniforms, float64 → float32 on upload."""
    return {
        "u_c": g.c_px,
        "u_f": g.f_px,
        "u_inv_f": (1.0 / g.f_px[0], 1.0 / g.f_px[1]),
        "u_n": tuple(float(v) for v in g.n_C_km),
        "u_s": tuple(float(v) for v in g.s_C),
        "u_projected": int(g.projected),
        "u_uv_n": g.uv_n,
        "u_px_int": g.px_n_int,
        "u_px_frac": g.px_n_frac,
    }


def _frame_values(g: FrameGeometry) -> dict[str, object]:
    """The frame geometry's and the coma's scalar uniforms (set_frame_uniforms's and the
    coma pass's radii, weights and geometry texture unit)."""
    return {
        **_geometry_values(g),
        "u_R_in": g.R_inner_km,
        "u_R_max": g.R_max_km if g.R_max_km is not None else -1.0,
        "u_w": g.weights,
        "u_geom": 1,
    }


def set_frame_uniforms(prog: moderngl.Program, g: FrameGeometry) -> None:
    """Upload the frame geometry (float64 → float32) to any program that uses it."""
    for name, value in _geometry_values(g).items():
        if name in prog:
            prog[name].value = value


def log_phase_table() -> np.ndarray:
    """The Halley–Marcus table as (181, 2) float32: ln Φ and its step to the next degree.

    One lookup per pixel gives both ends of the interpolation (np.interp in log Φ).
    """
    _, phi = halley_marcus_table()
    ln = np.log(phi)
    return np.stack([ln, np.append(np.diff(ln), 0.0)], axis=1).astype("f4")


_LOG_PHASE = log_phase_table().tobytes()


def set_phase_uniforms(prog: moderngl.Program, spec: PhaseFunctionSpec, unit: int = 0) -> None:
    """The phase function's uniforms (``unit`` is unused; kept for callers' signature)."""
    kind = 0 if spec.kind == "halley-marcus" else 1
    for name, value in (("u_phase_kind", kind), ("u_hg_g", spec.g)):
        if name in prog:  # a specialised program may have compiled some out
            prog[name].value = value
    if kind == 0 and "u_log_phase" in prog:
        prog["u_log_phase"].write(_LOG_PHASE)


class ComaPass:
    """Full-screen pass writing coma + nucleus radiance into an R32F target."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self._programs: dict[tuple, tuple[moderngl.Program, moderngl.VertexArray]] = {}
        self._cells_prog: moderngl.Program | None = None
        self._interp_prog: moderngl.Program | None = None
        self._cells_size = (1, 1)
        self._reduced: dict[tuple[int, int], ReducedTargets] = {}
        self._phase_of: dict[int, PhaseFunctionSpec] = {}  # program id → phase uploaded
        # The footprints' or regions' triangles [px], rewritten each frame.
        self._poly_vbo = ctx.buffer(reserve=_POLY_VBO_BYTES, dynamic=True)

    def program(self, key: tuple) -> moderngl.Program:
        """The variant for (bounded, use_stop, shadow, coma_on, n_jets, geom[, tail[,
        rate]]), built once."""
        if key not in self._programs:
            rate = key[7] if len(key) > 7 else "pixel"
            vs = {"reduced": CELLS_VS, "jets": JET_VS, "regions": JET_VS}.get(rate, FULLSCREEN_VS)
            prog = self.ctx.program(vertex_shader=vs, fragment_shader=coma_fragment_shader(*key))
            if rate in ("jets", "regions"):
                vao = self.ctx.vertex_array(prog, [(self._poly_vbo, "2f4", "in_px")])
            else:
                vao = self.ctx.vertex_array(prog, [])
            self._programs[key] = (prog, vao)
        return self._programs[key][0]

    def render(
        self,
        g: FrameGeometry,
        phase: PhaseFunctionSpec,
        geom_tex: moderngl.Texture,
        use_stop: bool,
        shadow: bool,
        coma_on: bool,
        box: tuple[int, int, int, int] | None = None,
        tail: TailLayer | None = None,
        tolerance: float | None = None,
        r_bound_km: float = 0.0,
    ) -> None:
        """Draw into the currently bound framebuffer (size ``g.width_px × g.height_px``).

        ``box`` (x0, y0, x1, y1): where ``geom_tex`` holds this frame's nucleus pass
        (None: everywhere); elsewhere no surface and no nucleus light. ``tail``: a
        prepared :class:`~renderer.gl.tail_layer.TailLayer` to add (the ``TAIL`` variant).
        ``tolerance`` [W m⁻² sr⁻¹ nm⁻¹]: the coma at a reduced rate within it
        (:mod:`renderer.gl.coma_reduced`; ``r_bound_km`` the nucleus's bounding radius),
        except with the tail, which takes every pixel, and where the nucleus's exact zone
        covers most of the image (``coma_reduced.worth_it``); None: every pixel. Jets are
        exact per pixel either way: per pixel with the nucleus projected, drawn region by
        region of overlapping footprints, each pixel carrying only its cones' code; at the
        reduced rate, added after the jet-free coma by one additive pass per cone over its
        footprint; with the tail or the nucleus not projected, inside the one coma pass.
        """
        coma_on = coma_on and any(w != 0.0 for w in g.weights)
        n_jets = g.jet_axes_C.shape[0] if coma_on else 0
        if n_jets > MAX_JETS:
            raise ValueError(f"the GL coma pass renders 0 to {MAX_JETS} jets, got {n_jets}")
        on = tail is not None
        separate = n_jets > 0 and not on
        case = (g.R_max_km is not None, use_stop, shadow, coma_on, 0 if separate else n_jets)
        w, h = g.width_px, g.height_px
        x0, y0, x1, y1 = box if box is not None else (0, 0, w, h)
        # each cone's footprint, once a frame for the regions and the additive jet pass
        polys = [cone_footprint_px(g, k) for k in range(n_jets)] if separate else []
        rate = "pixel"
        if (tolerance is not None and coma_on and case[4] == 0 and not on
                and worth_it(g, r_bound_km)):
            self._reduced_samples(case, g, phase, geom_tex, tolerance, r_bound_km)
            rate = "reduced"
        elif separate and g.projected:
            tiles = self._region_triangles(g, polys)
            if tiles is not None:
                self._draw_regions(case[:4], g, phase, geom_tex, (x0, y0, x1, y1), tiles)
                return
        if (x0, y0, x1, y1) == (0, 0, w, h):
            self._draw((*case, True, on, rate), g, phase, geom_tex, tail)
        else:
            # Outside the box there is no surface: a variant without the geometry fetch (an
            # RGBA32F fetch is a third of the pass on llvmpipe) covers the frame, then the
            # fetching one redraws the box.
            # With the surface stop, outside the inner sphere's image a ray is one segment:
            # that variant first, the sphere's pixel rectangle redrawn with the split.
            inner = inner_rect(g) if rate == "pixel" and use_stop else None
            self._draw((*case, False, on, rate, False, inner is not None), g, phase, geom_tex,
                       tail)
            if inner is not None:
                self.ctx.scissor = _scissor(inner)
                self._draw((*case, False, on, rate), g, phase, geom_tex, tail)
                self.ctx.scissor = None
            if x1 > x0 and y1 > y0:
                self.ctx.scissor = (x0, y0, x1 - x0, y1 - y0)
                self._draw((*case, True, on, rate), g, phase, geom_tex, tail)
                self.ctx.scissor = None
        if separate:
            self._draw_jets(case[:4], g, phase, geom_tex, (x0, y0, x1, y1), polys)

    def _region_triangles(
        self, g: FrameGeometry, polys: list[np.ndarray]
    ) -> dict[tuple[int, ...], np.ndarray] | None:
        """The image tiled by the sets of cone footprints ``polys`` (None: too many
        triangles)."""
        tiles = regions(polys, g.width_px, g.height_px)
        n = sum(len(t) for t in tiles.values())
        return tiles if n * 8 <= _POLY_VBO_BYTES else None

    def _draw_regions(
        self,
        case: tuple,
        g: FrameGeometry,
        phase: PhaseFunctionSpec,
        geom_tex: moderngl.Texture,
        box: tuple[int, int, int, int],
        tiles: dict[tuple[int, ...], np.ndarray],
    ) -> None:
        """Coma and jets per pixel, each region with the variant carrying its cones only
        (every pixel is in exactly one region: :mod:`renderer.gl.jet_regions`)."""
        order = sorted(tiles)
        m = g.jet_axes_C.shape[0]
        # Formed once a frame and cut per region: a dozen draws' uniforms would otherwise
        # cost more CPU than the jets' shading saves.
        per_cone = {**outline_uniforms(g, list(range(m))),
                    "u_jet_axis_f": g.jet_axes_C.astype("f4").ravel(),
                    "u_jet_cs_f": np.stack([g.jet_cos, np.sqrt((1.0 - g.jet_cos)
                                                               * (1.0 + g.jet_cos))],
                                           axis=1).astype("f4").ravel()}
        common = _frame_values(g)
        common["u_jet_w"] = g.jet_weight
        common["u_image_size"] = (float(g.width_px), float(g.height_px))
        geom_tex.use(1)
        x0, y0, x1, y1 = box
        full = (x0, y0, x1, y1) == (0, 0, g.width_px, g.height_px)
        # As the per-pixel pass: without the geometry fetch outside the nucleus's box, then
        # the box redrawn with it — there in one draw carrying every cone whose region
        # meets the box (a cone whose footprint misses a pixel adds exactly nothing to it,
        # and the box is a few pixels; a draw per region would cost more than they do).
        in_box = sorted({k for c in order if _meets_box(tiles[c], box) for k in c})
        w, h = float(g.width_px), float(g.height_px)
        rect = np.array([[-0.5, -0.5], [w - 0.5, -0.5], [w - 0.5, h - 0.5],
                         [-0.5, -0.5], [w - 0.5, h - 0.5], [-0.5, h - 0.5]])
        tiles = {**tiles, "box": rect, "inner": rect}
        order = [*order, "box", "inner"]
        # With the surface stop, outside the inner sphere's image a ray is one segment: the
        # regions drawn so, then the sphere's rectangle redrawn with the split (one draw,
        # as the box), then the box with the geometry.
        inner = inner_rect(g) if not full and case[1] else None
        in_inner = [] if inner is None else sorted(
            {k for c in order if isinstance(c, tuple) and _meets_box(tiles[c], inner)
             for k in c})
        passes = [(True, None, order[:-2])] if full else [
            (False, None, order[:-2]), (True, (x0, y0, x1 - x0, y1 - y0), ["box"])]
        if inner is not None:
            passes.insert(1, (False, _scissor(inner), ["inner"]))
        no_inner = inner is not None
        self._poly_vbo.write(np.concatenate([tiles[k] for k in order]).astype("f4").tobytes())
        offsets = dict(zip(order, np.cumsum([0] + [len(tiles[k]) for k in order]), strict=False))
        for geom, scissor, draws in passes:
            if draws == ["box"] and not (x1 > x0 and y1 > y0):
                continue
            self.ctx.scissor = scissor
            for region in draws:
                n, first = len(tiles[region]), int(offsets[region])
                cones = {"box": tuple(in_box), "inner": tuple(in_inner)}.get(region, region)
                key = (*case, len(cones), geom, False, "regions", bool(cones),
                       no_inner and not geom and region != "inner")
                p = self.program(key)
                for name, value in common.items():
                    if name in p:
                        p[name].value = value
                if cones:
                    for name, value in _pick(per_cone, list(cones), m).items():
                        if name in p:
                            if isinstance(value, np.ndarray):
                                p[name].write(value.tobytes())
                            else:
                                p[name].value = value
                if self._phase_of.get(id(p)) != phase:  # the table is the same every frame
                    set_phase_uniforms(p, phase)
                    self._phase_of[id(p)] = phase
                self._programs[key][1].render(moderngl.TRIANGLES, vertices=n, first=first)
        self.ctx.scissor = None

    def _draw_jets(
        self,
        case: tuple,
        g: FrameGeometry,
        phase: PhaseFunctionSpec,
        geom_tex: moderngl.Texture,
        box: tuple[int, int, int, int],
        polys: list[np.ndarray],
    ) -> None:
        """Each cone's part of the column, added over its footprint ``polys[k]`` (one draw
        per cone)."""
        fans = [_fan_triangles(poly) for poly in polys]
        self._poly_vbo.write(np.concatenate(fans).astype("f4").tobytes())
        key = (*case, 1, False, False, "jets", g.projected)
        p = self.program(key)
        self._set_common(p, g, phase, geom_tex)
        p["u_image_size"].value = (float(g.width_px), float(g.height_px))
        if "u_box" in p:
            p["u_box"].value = box
        ctx = self.ctx
        ctx.enable(moderngl.BLEND)
        ctx.blend_func = moderngl.ONE, moderngl.ONE
        ctx.blend_equation = moderngl.FUNC_ADD
        first = 0
        for k, fan in enumerate(fans):
            self._set_jets(p, g, slice(k, k + 1))
            if g.projected:
                self._set_outline(p, g, [k])
            self._programs[key][1].render(moderngl.TRIANGLES, vertices=len(fan), first=first)
            first += len(fan)
        ctx.disable(moderngl.BLEND)

    def _reduced_samples(
        self,
        case: tuple,
        g: FrameGeometry,
        phase: PhaseFunctionSpec,
        geom_tex: moderngl.Texture,
        tolerance: float,
        r_bound_km: float,
    ) -> None:
        """The lattice and the cell test (renderer.gl.coma_reduced), left bound for the
        ``REDUCED`` variant; the caller's framebuffer and viewport are restored."""
        ctx = self.ctx
        fbo, viewport = ctx.fbo, ctx.viewport
        size = (g.width_px, g.height_px)
        if self._cells_prog is None or self._interp_prog is None:
            self._cells_prog = ctx.program(vertex_shader=FULLSCREEN_VS,
                                           fragment_shader=cells_fragment_shader())
            self._interp_prog = ctx.program(vertex_shader=FULLSCREEN_VS,
                                            fragment_shader=interp_fragment_shader())
        if size not in self._reduced:
            self._reduced[size] = ReducedTargets(ctx, *size, self._cells_prog,
                                                 self._interp_prog)
        rt = self._reduced[size]
        rt.lattice_fbo.use()
        ctx.viewport = (0, 0, *rt.lattice_size)
        self._draw((*case, False, False, "lattice"), g, phase, geom_tex)
        rt.cells_fbo.use()
        ctx.viewport = (0, 0, *rt.cells_size)
        p = self._cells_prog
        set_frame_uniforms(p, g)
        for name, value in {**zone_uniforms(g, r_bound_km), "u_tol": tolerance}.items():
            if name in p:
                p[name].value = value
        rt.lattice.use(_LATTICE_UNIT)
        p["u_lattice"].value = _LATTICE_UNIT
        rt.cells_vao.render(moderngl.TRIANGLES, vertices=3)
        rt.cells.use(_CELLS_UNIT)
        self._cells_size = rt.cells_size
        fbo.use()
        ctx.viewport = viewport
        # Every pixel interpolated first; the failed cells are then drawn over exactly.
        p = self._interp_prog
        p["u_lattice"].value = _LATTICE_UNIT
        rt.interp_vao.render(moderngl.TRIANGLES, vertices=3)

    def _draw(
        self,
        key: tuple,
        g: FrameGeometry,
        phase: PhaseFunctionSpec,
        geom_tex: moderngl.Texture,
        tail: TailLayer | None = None,
    ) -> None:
        p = self.program(key)
        n_jets, coma_on = key[4], key[3]
        if n_jets:
            self._set_jets(p, g, slice(0, n_jets))
        self._set_common(p, g, phase if coma_on or tail is not None else None, geom_tex)
        extra = {"u_step": float(HALF_STEP), "u_cells": _CELLS_UNIT,
                 "u_cells_size": self._cells_size,
                 "u_image_size": (float(g.width_px), float(g.height_px))}
        for name, value in extra.items():
            if name in p:  # the lattice / reduced variants only
                p[name].value = value
        if tail is not None:
            tail.bind(p)
        if len(key) > 7 and key[7] == "reduced":
            n = self._cells_size[0] * self._cells_size[1]
            self._programs[key][1].render(moderngl.TRIANGLE_STRIP, vertices=4, instances=n)
        else:
            self._programs[key][1].render(moderngl.TRIANGLES, vertices=3)

    @staticmethod
    def _set_jets(p: moderngl.Program, g: FrameGeometry, which: slice | list[int]) -> None:
        """The cones ``which`` (float64 and float32 copies) and the frame's float64 rays."""
        cos = g.jet_cos[which]
        cs = np.stack([cos, np.sqrt((1.0 - cos) * (1.0 + cos))], axis=1)
        arrays = {"u_jet_axis": g.jet_axes_C[which], "u_jet_cs": cs}
        for name, value in arrays.items():
            for suffix, dtype in (("", "f8"), ("_f", "f4")):
                if name + suffix in p:
                    p[name + suffix].write(value.astype(dtype).tobytes())
        if "u_jet_w" in p:
            p["u_jet_w"].value = g.jet_weight
        doubles = {
            "u_n_d": g.n_C_km, "u_c_d": g.c_px, "u_inv_f_d": 1.0 / np.asarray(g.f_px),
            "u_uv_n_d": g.uv_n, "u_px_n_d": np.add(g.px_n_int, g.px_n_frac),
        }
        for name, value in doubles.items():
            if name in p:  # compiled out where no ray of the frame needs them
                p[name].write(np.asarray(value, dtype="f8").tobytes())

    @staticmethod
    def _set_outline(p: moderngl.Program, g: FrameGeometry, cones: list[int],
                     every: dict | None = None) -> None:
        """The outline uniforms of ``cones``, cut from ``every`` (outline_uniforms of all
        the frame's cones, formed once a frame) where given."""
        values = (outline_uniforms(g, cones) if every is None
                  else _pick(every, cones, g.jet_axes_C.shape[0]))
        for name, value in values.items():
            if name not in p:
                continue
            if isinstance(value, np.ndarray):
                p[name].write(value.tobytes())
            else:
                p[name].value = value

    @staticmethod
    def _set_common(p: moderngl.Program, g: FrameGeometry, phase: PhaseFunctionSpec | None,
                    geom_tex: moderngl.Texture) -> None:
        """The frame geometry, radii, weights, geometry texture and (given) phase."""
        set_frame_uniforms(p, g)
        values = {
            "u_R_in": g.R_inner_km,
            "u_R_max": g.R_max_km if g.R_max_km is not None else -1.0,
            "u_w": g.weights,
            "u_geom": 1,
        }
        for name, value in values.items():
            if name in p:
                p[name].value = value
        geom_tex.use(1)
        if phase is not None:
            set_phase_uniforms(p, phase)

    def release(self) -> None:
        for prog, vao in self._programs.values():
            vao.release()
            prog.release()
        self._programs.clear()
        self._phase_of.clear()
        self._poly_vbo.release()
        for rt in self._reduced.values():
            rt.release()
        self._reduced.clear()
        for prog in (self._cells_prog, self._interp_prog):
            if prog is not None:
                prog.release()
        self._cells_prog = self._interp_prog = None


def _fan_triangles(poly: np.ndarray) -> np.ndarray:
    """A convex polygon (n, 2) as n − 2 triangles (3(n − 2), 2) fanned from its first vertex."""
    i = np.arange(1, len(poly) - 1)
    return poly[np.stack([np.zeros_like(i), i, i + 1], axis=1).ravel()]


def _meets_box(tris: np.ndarray, box: tuple[int, int, int, int]) -> bool:
    """Whether the triangles' bounding box meets the window box (x0, y0, x1, y1) [px
    edges; triangles in pixel-centre coordinates]."""
    lo, hi = tris.min(axis=0) + 0.5, tris.max(axis=0) + 0.5
    return bool(lo[0] < box[2] and hi[0] > box[0] and lo[1] < box[3] and hi[1] > box[1])


def _pick(every: dict, cones: list[int], m: int) -> dict:
    """The per-cone rows of ``cones`` from per-cone uniforms of all ``m`` cones (arrays
    hold ``len // m`` floats per cone; scalars are shared)."""
    out = {}
    for name, value in every.items():
        if isinstance(value, np.ndarray):
            out[name] = value.reshape(m, -1)[cones].ravel()
        else:
            out[name] = value
    return out


def _scissor(rect: tuple[int, int, int, int]) -> tuple[int, int, int, int]:
    x0, y0, x1, y1 = rect
    return (x0, y0, x1 - x0, y1 - y0)


def inner_rect(g: FrameGeometry) -> tuple[int, int, int, int] | None:
    """A pixel rectangle (x0, y0, x1, y1) outside which no ray passes within the inner
    sphere in front of the camera (proven by ``inner_sphere_outside``), clipped to the
    image; None where none is found (then every ray takes the split)."""
    n = np.asarray(g.n_C_km, dtype=np.float64)
    r = float(np.linalg.norm(n))
    if not (g.projected and n[2] > 0.0) or g.R_inner_km >= r:
        return None
    half = 1.5 * max(g.f_px) * math.tan(math.asin(g.R_inner_km / r)) / (n[2] / r) ** 2 + 3.0
    px, py = g.px_n_int[0] + g.px_n_frac[0], g.px_n_int[1] + g.px_n_frac[1]
    w, h = g.width_px, g.height_px
    rect = (max(0, math.floor(px - half)), max(0, math.floor(py - half)),
            min(w, math.ceil(px + half) + 1), min(h, math.ceil(py + half) + 1))
    # Redrawn with the split, the rectangle must stay small to pay (a close nucleus's
    # sphere covers most of the frame: then every ray takes the split, as before).
    if (rect[2] - rect[0]) * (rect[3] - rect[1]) > INNER_RECT_MAX_FRACTION * w * h:
        return None
    return rect if inner_sphere_outside(g, rect) else None


def inner_sphere_outside(g: FrameGeometry, box: tuple[int, int, int, int]) -> bool:
    """Whether every pixel outside ``box`` (x0, y0, x1, y1: pixels x0 ≤ i < x1, y0 ≤ j < y1)
    has its ray at least R_in from the nucleus's centre, in front of the camera.

    The rays within R_in form the cone of half-angle α = asin(R_in/|n|) about n̂ (rays
    pointing away from the nucleus meet the sphere behind the camera: one segment
    either way). That cone misses every pixel centre outside the box when it lies
    strictly between the planes through the camera and the nearest outside centres'
    rows and columns: m̂·n̂ > sin α for each plane's inward normal m, and in front of the
    camera, n̂_z > sin α (a side at the image's edge has no pixel beyond). α is widened
    by 1e-6 relative and absolute, so float32 rays (~1e-7) cannot cross it."""
    x0, y0, x1, y1 = box
    if not (x1 > x0 and y1 > y0):
        return False
    n = np.asarray(g.n_C_km, dtype=np.float64)
    r = float(np.linalg.norm(n))
    ratio = g.R_inner_km * (1.0 + 1e-6) / r
    if ratio >= 1.0:
        return False
    sin_a = math.sin(math.asin(ratio) + 1e-6)
    nh = n / r
    if not nh[2] > sin_a:
        return False
    (cx, cy), (fx, fy) = g.c_px, g.f_px
    u_lo, u_hi = (x0 - 1 - cx) / fx, (x1 - cx) / fx  # the outside centres' columns
    v_lo, v_hi = (y0 - 1 - cy) / fy, (y1 - cy) / fy  # and rows
    sides = ((x0 > 0, (1.0, 0.0, -u_lo)), (x1 < g.width_px, (-1.0, 0.0, u_hi)),
             (y0 > 0, (0.0, 1.0, -v_lo)), (y1 < g.height_px, (0.0, -1.0, v_hi)))
    for outside, m in sides:
        if not outside:
            continue  # the box reaches the image's edge: no pixel beyond it
        mv = np.asarray(m)
        if not float(mv @ nh) / float(np.linalg.norm(mv)) > sin_a:
            return False
    return True
