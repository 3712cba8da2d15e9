"""The dust tail in GL: the Finson–Probstein sky-plane map as a float32 texture, sampled per
fragment by the coma pass (its ``TAIL`` variant) and added to the coma before the clamp.

Per fragment, as :meth:`renderer.tail.TailMap.sample` does in float64: the pixel (u, v)
(OpenCV convention: the GL window's row j is image row j, so no flip) goes through the
map's 3×3 homography, g = H (u, v, 1)ᵀ; the layer is zero where g_z ≤ 0 (the ray misses
the plane), outside the grid's node range [0, n − 1] (scipy's ``map_coordinates`` with
``mode="constant"``, which the reference uses, interpolates nothing beyond the outer
nodes) and inside the join radius ρ_J; elsewhere it is the bilinear interpolation of the
four surrounding nodes, and the radiance E☉(r_h)/π · Φ(α) · column with the coma shader's
own Φ(α). Coma and tail are summed and clamped at ≥ 0 (the tail is signed: radiation
pressure removes dust sunward of the apex), as in :func:`renderer.reference.render`.

Why the bilinear is written out (one ``texelFetch`` of the cell's four corners, stored as
one RGBA32F texel, :func:`cell_corners`) instead of the sampler's LINEAR filter: texture
units interpolate with fixed-point weights (8 fractional bits on common GPUs, the D3D
minimum), a position error of up to 2⁻⁹ of a cell.

Why float64 from the pixel to the interpolated value (GLSL 4 doubles; the texels stay the
map's own float32 values): in float32 the fragment's grid position is good to a few ulp
of n/2, ≈ 2e-5 cells for n = 256, even with the homography re-based and scaled as below.
The map has shell rims with relative gradients ~1 per cell, where that is ~1e-4 relative
error (measured p99.9: 1.7e-4), and the layer is signed, so near its zero crossings the
bilinear sum cancels and float32 gives percent-level relative errors (measured: 7e-3).
In float64 the layer is the reference's to ~1e-6 (the float32 phase function and final
rounding). Doubles cost llvmpipe ≈ 14 ms a 1024² frame (a GPU with fp64 units, little).
The homography is still re-based on the CPU to the principal point and to an integer grid
node near the map's centre, and scaled so that g_z ≈ 1 on the boresight.

Assumptions and limitations: the map is uploaded only when the caller hands over a
different :class:`~renderer.tail.TailMap` object (a :class:`~renderer.tail.TailCache`
returns the same object until it refreshes); the GL must run fp64 (core since 4.0); the
phase factor and the sum with the coma are float32, as in the coma pass.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import TYPE_CHECKING

import moderngl
import numpy as np
from numpy.typing import NDArray

from renderer.radiometry import solar_irradiance_W_m2_nm
from renderer.scene import Scene

if TYPE_CHECKING:  # typing only: renderer.tail imports astropy
    from renderer.tail import TailMap

__all__ = ["TAIL_GLSL", "TAIL_UNIT", "TailLayer", "TailUniforms", "cell_corners",
           "tail_uniforms"]

F64 = NDArray[np.float64]
TAIL_UNIT = 2  # texture unit of the map (unit 1 holds the nucleus pass's geometry)

TAIL_GLSL = """
uniform sampler2D u_tail;     // cell (j1, j2)'s corners c00, c10, c01, c11, RGBA32F
uniform dvec2 u_tail_c;       // principal point [px]
uniform dvec3 u_tail_h[3];    // rows of the re-based homography (see renderer.gl.tail_layer)
uniform ivec2 u_tail_k;       // integer grid node the homography is based on; last cell n - 2
uniform dvec2 u_tail_range;   // node range [-k, n - 1 - k] in the based coordinates
uniform double u_tail_shift;  // (k + 1/2 - n/2): based coordinate -> offset from the centre
uniform double u_tail_join2;  // (rho_J / cell)^2
uniform float u_tail_scale;   // E_sun(r_h) / pi
// The map's column at pixel px (OpenCV pixel coordinates), zero off the plane, off the
// node range and inside the join radius; bilinear over the cell's corners. Float64 from
// the pixel to the interpolated value (see the module docstring for why); the texels are
// the map's own float32 values.
float tail_column(vec2 px) {
    dvec3 p = dvec3(dvec2(px) - u_tail_c, 1.0lf);
    double gz = dot(u_tail_h[2], p);
    if (!(gz > 0.0lf)) return 0.0;
    double inv = 1.0lf / gz;
    dvec2 r = dvec2(dot(u_tail_h[0], p), dot(u_tail_h[1], p)) * inv;
    if (any(lessThan(r, dvec2(u_tail_range.x))) || any(greaterThan(r, dvec2(u_tail_range.y))))
        return 0.0;
    dvec2 rc = r + u_tail_shift;
    if (dot(rc, rc) < u_tail_join2) return 0.0;
    ivec2 i0 = min(ivec2(floor(r)) + u_tail_k.x, ivec2(u_tail_k.y));
    dvec2 f = r - dvec2(i0 - u_tail_k.x);
    dvec4 c = dvec4(texelFetch(u_tail, i0, 0));
    double lo = (1.0lf - f.x) * c.x + f.x * c.y;
    double hi = (1.0lf - f.x) * c.z + f.x * c.w;
    return float((1.0lf - f.y) * lo + f.y * hi);
}
"""


@dataclass(frozen=True, slots=True)
class TailUniforms:
    """The per-frame uniforms of the tail variant (float64, uploaded as doubles).

    ``h_rows`` maps (u − c_x, v − c_y, 1) to (j1 − k, j2 − k, 1)·w with w > 0 where the ray
    meets the map's plane; ``k`` the integer base node; ``n`` the grid size.
    """

    h_rows: F64  # (3, 3)
    c_px: tuple[float, float]  # principal point
    k: int
    n: int
    join2_cells: float
    scale: float  # E☉(r_h)/π [W m⁻² nm⁻¹ sr⁻¹]


def cell_corners(column: NDArray[np.float32]) -> NDArray[np.float32]:
    """(n − 1, n − 1, 4): each grid cell's four corner nodes (c00, c10, c01, c11).

    One RGBA32F fetch per fragment instead of four R32F ones: on llvmpipe a texel fetch
    costs about as much as the rest of the tail's arithmetic, whatever its width.
    """
    c = np.asarray(column, dtype=np.float32)
    return np.ascontiguousarray(
        np.stack([c[:-1, :-1], c[:-1, 1:], c[1:, :-1], c[1:, 1:]], axis=-1)
    )


def tail_uniforms(scene: Scene, tmap: TailMap) -> TailUniforms:
    """Re-base and scale ``tmap``'s pixel → grid homography for ``scene``'s camera."""
    n = int(tmap.column.shape[0])
    if tmap.column.shape != (n, n):
        raise ValueError(f"expected a square tail map, got shape {tmap.column.shape}")
    k = (n - 1) // 2
    cx, cy = scene.camera.principal_point_px
    to_px = np.array([[1.0, 0.0, cx], [0.0, 1.0, cy], [0.0, 0.0, 1.0]])
    to_based = np.array([[1.0, 0.0, -k], [0.0, 1.0, -k], [0.0, 0.0, 1.0]])
    h = to_based @ tmap.homography_grid_from_px(scene) @ to_px
    # Any positive factor leaves the map unchanged; this one makes g_z ≈ 1 on the boresight.
    cam = scene.camera
    half = np.array([0.5 * cam.width_px, 0.5 * cam.height_px, 1.0])
    z_scale = float(np.max(np.abs(h[2]) * half))
    if not z_scale > 0.0:
        raise ValueError(f"the tail map's homography has a zero third row: {h[2]}")
    return TailUniforms(
        h_rows=h / z_scale,
        c_px=(float(cx), float(cy)),
        k=k,
        n=n,
        join2_cells=(tmap.join_radius_km / tmap.cell_km) ** 2,
        scale=solar_irradiance_W_m2_nm(scene.sun.r_h_au) / math.pi,
    )


class TailLayer:
    """The tail map's texture (re-uploaded only for a new map) and its per-frame uniforms."""

    def __init__(self, ctx: moderngl.Context) -> None:
        self.ctx = ctx
        self.uploads = 0
        self._tex: moderngl.Texture | None = None
        self._source: TailMap | None = None
        self._uniforms: TailUniforms | None = None

    def prepare(self, scene: Scene, tmap: TailMap) -> TailLayer:
        """Upload ``tmap`` if it is not the map already resident; set this frame's geometry."""
        if tmap is not self._source:
            cells = cell_corners(tmap.column)
            size = (cells.shape[1], cells.shape[0])
            if self._tex is None or self._tex.size != size:
                if self._tex is not None:
                    self._tex.release()
                self._tex = self.ctx.texture(size, 4, dtype="f4")
                self._tex.filter = (moderngl.NEAREST, moderngl.NEAREST)
            self._tex.write(cells.tobytes())  # row j2 is texture row y = j2
            self._source = tmap
            self.uploads += 1
        self._uniforms = tail_uniforms(scene, tmap)
        return self

    def bind(self, prog: moderngl.Program) -> None:
        """Bind the texture to :data:`TAIL_UNIT` and write the uniforms into ``prog``."""
        u = self._uniforms
        if u is None or self._tex is None:
            raise RuntimeError("TailLayer.bind needs a map: call prepare(scene, tmap) first")
        self._tex.use(TAIL_UNIT)
        values = {"u_tail": TAIL_UNIT, "u_tail_k": (u.k, u.n - 2), "u_tail_scale": u.scale}
        doubles = {
            "u_tail_c": u.c_px,
            "u_tail_h": u.h_rows,
            "u_tail_range": (-u.k, u.n - 1 - u.k),
            "u_tail_shift": u.k + 0.5 - 0.5 * u.n,
            "u_tail_join2": u.join2_cells,
        }
        for name, value in values.items():
            if name in prog:
                prog[name].value = value
        for name, value in doubles.items():
            if name in prog:
                prog[name].write(np.asarray(value, dtype="f8").tobytes())

    def release(self) -> None:
        if self._tex is not None:
            self._tex.release()
            self._tex = None
        self._source = None
