"""The display chain on the GPU: radiance → the OLED's integer drive levels, in one GL pass.

The same mapping as :class:`harness.display.driver.DisplayDriver` (its CPU form is the
reference): the target radiance x = L · gain becomes a fractional drive level through the
calibration's piecewise-linear inverse (``np.interp``: clipped to the table, exact at its
nodes), then an integer: ⌊d + u⌋ with temporal dither u ∈ [0, 1), rint(d + u) clipped to
0..d_max with the fixed spatial pattern u ∈ [−½, ½), rint(d) without dither.

**Bit-exact with the CPU path.** Each fragment maps in float32 (a bracketed binary search
of the calibration table, one multiply-add). Its level can differ from the float64 one only
where d + u lies within ``eps`` of a rounding boundary (an integer for ⌊·⌋, a half-integer
for rint), ``eps`` bounding the float32 error for this table (:func:`float32_drive_error`):
those fragments — a few in a thousand — are flagged with ``NEAR_BIT`` (bit 15; levels have
≤ 12 bits) and the driver redoes them with its own numpy code
(:meth:`harness.display.driver.DisplayDriver.drive_levels`), so every level read back is
the CPU path's. In the texture itself a flagged level is the float32 one (bits 0–14,
within 1 LSB of the CPU's): what a window sink shows, masked with ``0x7fff``. The same
uniforms u are used: the driver draws them from its seeded stream and hands them over.
(Float64 in the shader was tried for those fragments: on llvmpipe it cost more than the
rest of the pass.)

Frame order (the hooks): render (a GL texture) → ``prewarp`` (helper calib's geometric
pre-warp, :mod:`renderer.gl.prewarp_pass`, a texture → texture callable) → drive-level
mapping (this pass) → ``marker`` (helper hilrt's frame marker, stamped into the drive-level
framebuffer) → the sink (a window shows the drive texture; the simulated camera reads the
levels back once, as uint16). ``prewarp`` fits ``PrewarpPass.run``; with it set the driver
also reads the warped frame back once (its flagged levels and clipped count need it).

Assumptions and limitations: a table of at most 8192 nodes with finite, strictly
increasing radiances (``DisplayCalibration`` checks this) and a float32 error bound under
¼ drive step; the clipped-pixel count is the driver's (on the host frame).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import moderngl
import numpy as np
from numpy.typing import NDArray

from renderer.gl.coma_pass import FULLSCREEN_VS

__all__ = ["NEAR_BIT", "DisplayPass", "DriveTable", "float32_drive_error"]

DITHER_MODES = ("none", "temporal", "spatial")
NEAR_BIT = 1 << 15  # flags a level within the float32 bound of a rounding boundary
MAX_NODES_4 = 2048  # vec4s of the node array (a quarter of llvmpipe's 16 384 components)
_SAFETY = 4.0  # on the float32 error bound (rounding counted once per operation)

DISPLAY_FS = """
#version 430
// Float32 table: x_j packed by four in a uniform array (llvmpipe gathers a uniform array
// far faster than a storage buffer), (slope_j, d_j) in an RG32F texture; the bucket
// texture brackets the search: bucket k of x's float bits holds (lo, hi) with
// x_lo <= x < x_hi for every x in it, so a few steps find np.interp's j.
uniform vec4 u_x4[N4];
uniform sampler2D u_sd;        // (slope_j, d_j), N x 1
uniform isampler2D u_bucket;   // (lo, hi), NB x 1
uniform int u_key0;            // float bits of the first bucket's start
#if DITHER == 1
uniform sampler2D u_u;         // temporal dither, [0, 1)
#elif DITHER == 2
uniform sampler2D u_ud;        // spatial dither, [-1/2, 1/2), rounded to float32
#endif
uniform sampler2D u_src;       // radiance [W m-2 sr-1 nm-1], R32F
uniform float u_gain_f;
uniform float u_eps;           // bound on |float32 - float64| of the level before rounding
uniform float u_max_drive;
uniform float u_x_first, u_x_last, u_d_first, u_d_last;
out uvec4 frag;

float x_at(int j) { return u_x4[j >> 2][j & 3]; }
// np.interp's index: the largest j < N - 1 with x_j <= x (x_0 <= x < x_{N-1}).
int search_f(float x) {
    int key = clamp((floatBitsToInt(x) - u_key0) >> SHIFT, 0, NB - 1);
    ivec2 b = texelFetch(u_bucket, ivec2(key, 0), 0).xy;
    int lo = b.x, hi = b.y;
    for (int s = 0; s < STEPS; ++s) {
        int mid = (lo + hi) >> 1;
        bool le = x_at(mid) <= x;
        lo = le ? mid : lo; hi = le ? hi : mid;
    }
    return lo;
}
float drive_f(float x) {
    if (x < u_x_first) return u_d_first;
    if (x >= u_x_last) return u_d_last;
    int j = search_f(x);
    vec2 sd = texelFetch(u_sd, ivec2(j, 0), 0).xy;
    return sd.x * (x - x_at(j)) + sd.y;
}
void main() {
    ivec2 ij = ivec2(gl_FragCoord.xy);
    float v = drive_f(texelFetch(u_src, ij, 0).r * u_gain_f);
#if DITHER == 1
    v += texelFetch(u_u, ij, 0).r;
    float fl = floor(v);
    bool near = v - fl < u_eps || v - fl > 1.0 - u_eps;
    uint level = uint(max(fl, 0.0));
#else
#if DITHER == 2
    v += texelFetch(u_ud, ij, 0).r;
#endif
    bool near = abs(v - floor(v) - 0.5) < u_eps;
    uint level = uint(clamp(roundEven(v), 0.0, u_max_drive));
#endif
    frag = uvec4(level | (near ? NEAR_BIT : 0u), 0u, 0u, 0u);
}
"""


@dataclass(frozen=True, slots=True)
class DriveTable:
    """A calibration's inverse as numpy's ``interp`` evaluates it: nodes, slopes, levels."""

    radiance: NDArray[np.float64]  # x_j [W m⁻² sr⁻¹ nm⁻¹], strictly increasing
    drive: NDArray[np.float64]  # d_j, increasing
    slope: NDArray[np.float64]  # (d_{j+1} − d_j)/(x_{j+1} − x_j), numpy's own, 0 at the end

    @classmethod
    def of(cls, radiance: NDArray[np.floating], drive: NDArray[np.floating]) -> DriveTable:
        x = np.asarray(radiance, dtype=np.float64)
        d = np.asarray(drive, dtype=np.float64)
        if x.ndim != 1 or x.size < 2 or x.size != d.size or np.any(np.diff(x) <= 0):
            raise ValueError(
                "a drive table needs >= 2 strictly increasing radiances, one drive level each; "
                f"got {x.size} radiances and {d.size} levels"
            )
        slope = np.append((d[1:] - d[:-1]) / (x[1:] - x[:-1]), 0.0)
        return cls(x, d, slope)

    def buckets(self, max_buckets: int = 16384) -> tuple[int, int, NDArray[np.int32], int]:
        """(key0, shift, (lo, hi) per bucket, steps): the float32 search's brackets.

        A positive float32's bit pattern is monotonic in its value, so buckets of 2^shift
        consecutive patterns from x_0's cover the table in near-logarithmic steps; bucket k
        holds the float32 search's (lo, hi), x_lo ≤ x < x_hi for every x in it, and
        ``steps`` bisections finish any bucket."""
        xf = self.radiance.astype(np.float32)
        key0 = int(xf[0].view(np.int32)) if xf[0] > 0 else 0
        span = int(xf[-1].view(np.int32)) - key0 + 1
        shift = max(math.ceil(math.log2(max(span / max_buckets, 1.0))), 0)
        nb = -(-span // (1 << shift))
        starts = key0 + (np.arange(nb, dtype=np.int64) << shift)
        ends = np.minimum(starts + (1 << shift) - 1, int(xf[-1].view(np.int32)))
        a = starts.astype(np.int32).view(np.float32)
        b = ends.astype(np.int32).view(np.float32)
        n = xf.size
        lo = np.clip(np.searchsorted(xf, a, side="right") - 1, 0, n - 2)
        hi = np.clip(np.searchsorted(xf, b, side="right"), 1, n - 1)
        hi = np.maximum(hi, lo + 1)
        width = int(np.max(hi - lo))
        steps = math.ceil(math.log2(width)) if width > 1 else 0
        return key0, shift, np.stack([lo, hi], axis=1).astype(np.int32), steps


def float32_drive_error(table: DriveTable) -> float:
    """A bound on |float32 − float64| of d + u before rounding, for any x in the table.

    Each float32 operation rounds by ≤ 2⁻²⁴ of its result: x·gain (two roundings) moves
    x by ≤ 2⁻²³|x|, the node x_j is stored to 2⁻²⁴|x_j|, so the level moves by
    ≤ slope_j · 2⁻²² max(|x_j|, |x_{j+1}|); the slope, the product, the sum with d_j and
    with u each add ≤ 2⁻²⁴ of a value ≤ d_max + 1. Counted with a safety factor of 4.
    """
    x = np.abs(table.radiance)
    reach = np.maximum(x[:-1], x[1:]) * np.abs(table.slope[:-1])
    top = float(np.max(np.abs(table.drive))) + 1.0
    return _SAFETY * (float(np.max(reach)) * 2.0**-22 + 4.0 * top * 2.0**-24)


class DisplayPass:
    """Radiance texture → uint16 drive levels (R16UI), with the pre-warp and marker hooks.

    ``prewarp`` (texture → texture) runs before the mapping, ``marker`` (drive-level
    framebuffer → None) after it; both None by default (helpers calib and hilrt set them).
    """

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.prewarp: Callable[[moderngl.Texture], moderngl.Texture] | None = None
        self.marker: Callable[[moderngl.Framebuffer], None] | None = None
        self._programs: dict[tuple, tuple[moderngl.Program, moderngl.VertexArray]] = {}
        self._table: DriveTable | None = None
        self._table_key: tuple | None = None
        self._textures: dict[tuple, moderngl.Texture] = {}
        self._bound: dict[str, moderngl.Texture] = {}
        self._targets: dict[tuple[int, int], tuple[moderngl.Texture, moderngl.Framebuffer]] = {}
        self._spatial_id: int | None = None
        self._eps = 0.0
        self.last_source: moderngl.Texture | None = None  # what the last render mapped

    def _texture(
        self, name: str, size: tuple[int, int], comps: int, dtype: str, data: bytes
    ) -> moderngl.Texture:
        """A NEAREST texture kept per (name, shape) and rewritten (cameras of several sizes
        may share the pass); ``self._bound[name]`` is the one last written."""
        key = (name, size, comps, dtype)
        tex = self._textures.get(key)
        if tex is None:
            tex = self.ctx.texture(size, comps, data, dtype=dtype)
            tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._textures[key] = tex
        else:
            tex.write(data)
        self._bound[name] = tex
        return tex

    def set_table(self, table: DriveTable) -> None:
        """Upload a calibration's inverse (kept until another table is set)."""
        if table is self._table:
            return
        eps = float32_drive_error(table)
        if eps >= 0.25:
            raise ValueError(
                f"this calibration's float32 error bound is {eps:.3g} drive steps; the "
                "GPU mapping needs < 0.25 (use the CPU DisplayDriver)"
            )
        n = table.radiance.size
        if n > 4 * MAX_NODES_4:
            raise ValueError(f"the GPU mapping takes up to {4 * MAX_NODES_4} nodes, got {n}")
        self._table, self._eps = table, eps
        key0, shift, brackets, steps = table.buckets()
        self._table_key = (n, shift, brackets.shape[0], steps)
        self._uniforms = {
            "u_key0": key0,
            "u_x_first": float(np.float32(table.radiance[0])),
            "u_x_last": float(np.float32(table.radiance[-1])),
            "u_d_first": float(np.float32(table.drive[0])),
            "u_d_last": float(np.float32(table.drive[-1])),
        }
        x4 = np.full(-(-n // 4) * 4, np.inf, dtype="f4")
        x4[:n] = table.radiance
        self._x4 = x4.tobytes()
        sd = np.stack([table.slope, table.drive], axis=1).astype("f4")
        self._texture("sd", (n, 1), 2, "f4", sd.tobytes())
        self._texture("bucket", (brackets.shape[0], 1), 2, "i4", brackets.tobytes())

    def _program(self, mode: int) -> tuple[moderngl.Program, moderngl.VertexArray]:
        assert self._table_key is not None
        n, shift, nb, steps = self._table_key
        key = (*self._table_key, mode)
        if key not in self._programs:
            defines = (
                f"#define N {n}\n#define N4 {-(-n // 4)}\n#define SHIFT {shift}\n"
                f"#define NB {nb}\n#define STEPS {steps}\n#define DITHER {mode}\n"
                f"#define NEAR_BIT {NEAR_BIT}u\n"
            )
            fs = DISPLAY_FS.replace("#version 430\n", "#version 430\n" + defines, 1)
            prog = self.ctx.program(vertex_shader=FULLSCREEN_VS, fragment_shader=fs)
            self._programs[key] = (prog, self.ctx.vertex_array(prog, []))
        return self._programs[key]

    def _target(self, w: int, h: int) -> tuple[moderngl.Texture, moderngl.Framebuffer]:
        # Kept per size: on Mesa, creating a framebuffer after releasing another raises
        # GL_INVALID_OPERATION inside moderngl's rebinding (as renderer.gl.frame's targets).
        if (w, h) not in self._targets:
            drive = self.ctx.texture((w, h), 1, dtype="u2")
            self._targets[(w, h)] = (drive, self.ctx.framebuffer([drive]))
        return self._targets[(w, h)]

    def upload(self, radiance: NDArray[np.float32]) -> moderngl.Texture:
        """A host radiance frame (h, w) float32 into this pass's source texture."""
        arr = np.ascontiguousarray(radiance, dtype=np.float32)
        h, w = arr.shape
        return self._texture("src", (w, h), 1, "f4", arr.tobytes())

    def render(
        self,
        src: moderngl.Texture,
        gain: float,
        max_drive: int,
        dither: str = "none",
        u: NDArray[np.floating] | None = None,
    ) -> moderngl.Framebuffer:
        """Map ``src`` (R32F radiance) to drive levels; returns the drive framebuffer.

        ``u``: the frame's dither, (h, w) float32 in [0, 1) for ``temporal``, float64 in
        [−½, ½) for ``spatial`` (uploaded once per pattern); None without dither.
        """
        if self._table is None:
            raise RuntimeError("DisplayPass.render needs a drive table (set_table) first")
        if dither not in DITHER_MODES:
            raise ValueError(f"dither must be one of {DITHER_MODES}, got {dither!r}")
        mode = DITHER_MODES.index(dither)
        if mode and (u is None or u.shape != (src.height, src.width)):
            raise ValueError(
                f"{dither} dither needs a ({src.height}, {src.width}) pattern, got "
                f"{None if u is None else u.shape}"
            )
        if self.prewarp is not None:
            src = self.prewarp(src)
        self.last_source = src
        w, h = src.width, src.height
        _, fbo = self._target(w, h)
        prog, vao = self._program(mode)
        units = {"u_src": src, "u_sd": self._bound["sd"], "u_bucket": self._bound["bucket"]}
        if mode == 1:
            assert u is not None
            units["u_u"] = self._texture(
                "u", (w, h), 1, "f4", np.ascontiguousarray(u, dtype=np.float32).tobytes()
            )
        elif mode == 2:
            assert u is not None
            if self._spatial_id != id(u) or "ud" not in self._bound:
                self._texture(
                    "ud", (w, h), 1, "f4", np.ascontiguousarray(u, dtype=np.float32).tobytes()
                )
                self._spatial_id = id(u)
            units["u_ud"] = self._bound["ud"]
        for unit, (name, tex) in enumerate(units.items()):
            tex.use(unit)
            if name in prog:  # a variant may have compiled a table out
                prog[name].value = unit
        values = {
            **self._uniforms,
            "u_gain_f": float(np.float32(gain)),
            "u_eps": self._eps,
            "u_max_drive": float(max_drive),
        }
        for name, value in values.items():
            if name in prog:
                prog[name].value = value
        prog["u_x4"].write(self._x4)
        fbo.use()
        self.ctx.viewport = (0, 0, w, h)
        vao.render(moderngl.TRIANGLES, vertices=3)
        if self.marker is not None:
            self.marker(fbo)
        return fbo

    def read_source(self) -> NDArray[np.float32]:
        """The frame the last render mapped (after the pre-warp), read back (h, w)."""
        if self.last_source is None:
            raise RuntimeError("DisplayPass.read_source before any render")
        src = self.last_source
        return np.frombuffer(src.read(), dtype=np.float32).reshape(src.height, src.width)

    def read(
        self, fbo: moderngl.Framebuffer, out: NDArray[np.uint16] | None = None
    ) -> NDArray[np.uint16]:
        """The drive levels read back once, (h, w) uint16, row y = image row y."""
        w, h = fbo.size
        if out is None:
            out = np.empty((h, w), np.uint16)
        fbo.read_into(out, components=1, dtype="u2")
        return out

    def release(self) -> None:
        # vertex arrays before their programs, framebuffers before their textures
        owned = [obj for pair in self._programs.values() for obj in reversed(pair)]
        owned += [obj for pair in self._targets.values() for obj in reversed(pair)]
        for obj in [*owned, *self._textures.values()]:
            obj.release()
        for table in (self._programs, self._targets, self._textures, self._bound):
            table.clear()
        self._table = None
