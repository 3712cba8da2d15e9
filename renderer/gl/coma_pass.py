"""The coma pass: the closed-form column integral per pixel, in a fragment shader.

Each fragment rebuilds its ray from the pixel centre and the float64-prepared frame
geometry (:mod:`renderer.gl.view`), cuts it into the lit, unoccluded segments exactly as
:func:`renderer.ray_segments.coma_segments` does (R_max, inner sphere, nucleus surface
from the nucleus pass, optional shadow cylinder), sums the stable closed form of every
segment (:mod:`renderer.gl.glsl`) and adds the nucleus pass's radiance. The multi-bin sum
collapses exactly onto three weights W0..W2 (:func:`renderer.coma_model.bin_weights`)
because I0, I1, I2 do not depend on the bin, so any number of bins costs one evaluation.

Assumptions and limitations: float32 throughout the shader (measured ≤ 1e-5 relative
against the float64 reference over the hard-case suite, tests/test_gl_coma.py); the
shadow is that of the inner sphere, as in the reference.
"""

from __future__ import annotations

import moderngl
import numpy as np

from renderer.gl.glsl import COLUMN, COMMON, PHASE, RAY
from renderer.gl.view import FrameGeometry
from renderer.phase import halley_marcus_table
from renderer.scene import PhaseFunctionSpec

__all__ = ["ComaPass", "FULLSCREEN_VS"]

FULLSCREEN_VS = """
#version 430
void main() {
    vec2 p = vec2(float((gl_VertexID << 1) & 2), float(gl_VertexID & 2));
    gl_Position = vec4(p * 2.0 - 1.0, 0.0, 1.0);
}
"""

RAY_GEOMETRY = """
uniform vec3 u_n;        // nucleus relative to the camera, C [km]
uniform vec3 u_s;        // nucleus -> Sun, C
uniform int u_projected;
uniform vec2 u_uv_n;
uniform vec2 u_px_int;
uniform vec2 u_px_frac;
// t0 = o.d, b = |o x d|, gamma = q^.s, delta = d.s, and the unit direction d.
void ray_geometry(vec2 px, out vec3 d, out float t0, out float b, out float g, out float dl) {
    vec3 w = ray_uv1(px);
    float inv_norm = 1.0 / sqrt(dot(w, w));
    d = w * inv_norm;
    vec3 c;   // n x d
    if (u_projected == 1) {
        vec2 duv = ((px - u_px_int) - u_px_frac) / u_f;
        c = u_n.z * vec3(-duv.y, duv.x, u_uv_n.x * duv.y - u_uv_n.y * duv.x) * inv_norm;
        t0 = -u_n.z * (u_uv_n.x * w.x + u_uv_n.y * w.y + 1.0) * inv_norm;
    } else {
        c = cross(u_n, d);
        t0 = -dot(u_n, d);
    }
    b = sqrt(dot(c, c));
    vec3 q = cross(c, d);   // closest-approach point relative to the nucleus
    g = b > 0.0 ? dot(q, u_s) / b : 0.0;
    dl = dot(d, u_s);
}
"""

COMA_FS = (
    "#version 430\n"
    + COMMON
    + COLUMN
    + PHASE
    + RAY
    + RAY_GEOMETRY
    + """
uniform float u_R_in;
uniform float u_R_max;      // <= 0: unbounded
uniform vec3 u_w;           // W0..W2 * E_sun/pi
uniform int u_use_stop;     // 1: the nucleus pass's x_hit ends the rays (mesh/ellipsoid)
uniform int u_shadow;
uniform int u_coma_on;
uniform sampler2D u_geom;   // (x_hit [km], s_hit [km], hit, 0)
uniform sampler2D u_nuc;    // nucleus radiance
out vec4 frag;

// [a, z] minus (c1, c2): two segments, possibly empty.
void cut(float a, float z, bool has, float c1, float c2, out vec4 seg) {
    if (!has || !(c2 > c1)) { seg = vec4(a, z, z, z); return; }
    seg = vec4(a, min(z, c1), max(a, c2), z);
}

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

void main() {
    vec2 px = pixel_coords();
    ivec2 ip = ivec2(gl_FragCoord.xy);
    float nuc = texelFetch(u_nuc, ip, 0).r;
    if (u_coma_on == 0) { frag = vec4(nuc, 0.0, 0.0, 0.0); return; }
    vec3 d; float t0, b, g, dl;
    ray_geometry(px, d, t0, b, g, dl);
    float INF = f_inf();
    float xa = t0, xz = INF;
    if (u_R_max > 0.0) {
        if (b < u_R_max) {
            float h = sqrt((u_R_max - b) * (u_R_max + b));
            xa = max(xa, -h); xz = h;
        } else { xa = 0.0; xz = 0.0; }
    }
    vec4 geom = texelFetch(u_geom, ip, 0);
    bool inner = b < u_R_in;
    float h_in = inner ? sqrt((u_R_in - b) * (u_R_in + b)) : 0.0;
    vec4 segs[2];   // each vec4 holds two segments (x_a, x_b, x_a', x_b')
    int n = 1;
    if (u_use_stop == 1) {
        if (geom.z > 0.5) xz = min(xz, geom.x);
        vec4 s2; cut(xa, xz, inner, -h_in, h_in, s2);
        segs[0] = s2;
    } else {
        if (inner && t0 < -h_in) xz = min(xz, -h_in);
        segs[0] = vec4(xa, xz, xz, xz);
    }
    if (u_shadow == 1) {
        float c1, c2;
        bool has = shadow_interval(b, g, dl, c1, c2);
        vec4 a0, a1;
        cut(segs[0].x, segs[0].y, has, c1, c2, a0);
        cut(segs[0].z, segs[0].w, has, c1, c2, a1);
        segs[0] = a0; segs[1] = a1; n = 2;
    }
    vec3 I = vec3(0.0);
    for (int k = 0; k < n; ++k) {
        I += column_integrals(b, segs[k].x, segs[k].y, g, dl);
        I += column_integrals(b, segs[k].z, segs[k].w, g, dl);
    }
    float rad = phase_function(phase_angle(d, u_s)) * dot(u_w, I);
    frag = vec4(rad + nuc, 0.0, 0.0, 0.0);
}
"""
)


def log_phase_texture(ctx: moderngl.Context) -> moderngl.Texture:
    """The Halley–Marcus table as a 181×1 R32F texture of ln Φ (np.interp in log Φ)."""
    _, phi = halley_marcus_table()
    tex = ctx.texture((phi.size, 1), 1, np.log(phi).astype("f4").tobytes(), dtype="f4")
    tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
    return tex


def set_frame_uniforms(prog: moderngl.Program, g: FrameGeometry) -> None:
    """Upload the frame geometry (float64 → float32) to any program that uses it."""
    values = {
        "u_c": g.c_px,
        "u_f": g.f_px,
        "u_n": tuple(float(v) for v in g.n_C_km),
        "u_s": tuple(float(v) for v in g.s_C),
        "u_projected": int(g.projected),
        "u_uv_n": g.uv_n,
        "u_px_int": g.px_n_int,
        "u_px_frac": g.px_n_frac,
    }
    for name, value in values.items():
        if name in prog:
            prog[name].value = value


def set_phase_uniforms(prog: moderngl.Program, spec: PhaseFunctionSpec, unit: int) -> None:
    prog["u_phase_kind"].value = 0 if spec.kind == "halley-marcus" else 1
    if "u_hg_g" in prog:
        prog["u_hg_g"].value = spec.g
    if "u_log_phase" in prog:
        prog["u_log_phase"].value = unit


class ComaPass:
    """Full-screen pass writing coma + nucleus radiance into an R32F target."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.prog = ctx.program(vertex_shader=FULLSCREEN_VS, fragment_shader=COMA_FS)
        self.vao = ctx.vertex_array(self.prog, [])
        self.phase_tex = log_phase_texture(ctx)

    def render(
        self,
        g: FrameGeometry,
        phase: PhaseFunctionSpec,
        geom_tex: moderngl.Texture,
        nucleus_tex: moderngl.Texture,
        use_stop: bool,
        shadow: bool,
        coma_on: bool,
    ) -> None:
        """Draw into the currently bound framebuffer (size ``g.width_px × g.height_px``)."""
        p = self.prog
        set_frame_uniforms(p, g)
        p["u_R_in"].value = g.R_inner_km
        p["u_R_max"].value = g.R_max_km if g.R_max_km is not None else -1.0
        p["u_w"].value = g.weights
        p["u_use_stop"].value = int(use_stop)
        p["u_shadow"].value = int(shadow)
        p["u_coma_on"].value = int(coma_on and any(w != 0.0 for w in g.weights))
        self.phase_tex.use(0)
        geom_tex.use(1)
        nucleus_tex.use(2)
        set_phase_uniforms(p, phase, 0)
        p["u_geom"].value = 1
        p["u_nuc"].value = 2
        self.vao.render(moderngl.TRIANGLES, vertices=3)

    def release(self) -> None:
        for obj in (self.vao, self.prog, self.phase_tex):
            obj.release()
