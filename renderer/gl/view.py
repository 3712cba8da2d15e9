"""Per-frame ray geometry for the GL passes, prepared on the CPU in float64.

The shader never sees the camera's position in the comet frame. It gets the nucleus
position relative to the camera in camera components, n_C, and the nucleus's projected
pixel split into an integer and a fractional part. Per pixel it forms Δu, Δv (the pixel's
normalised-coordinate offset from the projected nucleus) from small integers and the
fractional part, so in float32 they keep their full relative precision. With
n = n_z (u_n, v_n, 1) and d ∝ (u, v, 1),

    n × d ∝ n_z (−Δv, Δu, u_n Δv − v_n Δu),

which holds exactly and has no cancellation: b = |n × d| is then float32-accurate to a few
ulp however far the camera is (1 m at 10⁵ km, where the plain cross product of two
float32 vectors loses every digit). Where the nucleus is nearly abeam (|n_z| < 0.1 |n|)
every ray is ≥ ~80° from it, the plain cross product is well conditioned, and the shader
uses that ("direct" mode).

Assumptions and limitations: pinhole camera (distortion is the camera model's job); the
field of view must stay under ~140° for the direct mode's conditioning argument.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from renderer.coma import CameraInsideNucleusError
from renderer.coma_model import bin_weights
from renderer.jets import jet_axes_N
from renderer.nucleus import equivalent_radius_km
from renderer.radiometry import solar_irradiance_W_m2_nm
from renderer.scene import Nucleus, Scene

__all__ = ["FrameGeometry", "frame_geometry", "inner_radius_km", "IN_FRONT_COS"]

F64 = NDArray[np.float64]
_DIRECT_NZ_FRACTION = 0.1
# A body is in front of the camera when the cosine between its direction and the boresight
# exceeds this: the reference renderer's test (renderer.nucleus, ``centre_C[2] <= 1e-6``).
IN_FRONT_COS = 1e-6


def inner_radius_km(nucleus: Nucleus) -> float:
    """Radius of the sphere inside which the coma density is not defined [km].

    The same sphere as the reference renderer's: the volume-equivalent one.
    """
    return equivalent_radius_km(nucleus)


@dataclass(frozen=True, slots=True)
class FrameGeometry:
    """What the shaders need for one frame (float64 here, float32 once uploaded)."""

    width_px: int
    height_px: int
    c_px: tuple[float, float]  # principal point
    f_px: tuple[float, float]  # fx, fy
    n_C_km: F64  # nucleus position relative to the camera, C components
    s_C: F64  # unit vector nucleus → Sun, C components
    projected: bool  # True: the Δu/Δv form of b; False: the direct cross product
    uv_n: tuple[float, float]  # n_x/n_z, n_y/n_z (0 in direct mode)
    px_n_int: tuple[float, float]  # floor of the nucleus's projected pixel
    px_n_frac: tuple[float, float]  # the rest, in [0, 1)
    # The nucleus centre is in front of the camera (n̂_z > IN_FRONT_COS): only then is the
    # projected pixel a place on the image; behind the camera it is the mirror point.
    in_front: bool
    weights: tuple[float, float, float]  # W0, W1, W2 · E_sun/π [W m⁻² sr⁻¹ nm⁻¹ km]
    R_inner_km: float
    R_max_km: float | None
    jet_axes_C: F64  # (m, 3) unit cone axes, C; m = 0 without jets
    jet_cos: F64  # (m,) cos of the cones' half-angles
    jet_weight: float  # strength · W0 · E_sun/π [W m⁻² sr⁻¹ nm⁻¹ km]


def frame_geometry(scene: Scene) -> FrameGeometry:
    """The float64 per-frame geometry of ``scene``; refuses a camera inside the nucleus."""
    cam = scene.camera
    o_N = scene.pose.r_C
    R_in = inner_radius_km(scene.comet.nucleus)
    r_cam = float(np.linalg.norm(o_N))
    if r_cam <= R_in:
        raise CameraInsideNucleusError(
            f"camera at {r_cam:.6g} km from the nucleus centre is inside the nucleus's inner "
            f"sphere of radius {R_in:.6g} km"
        )
    dcm_CN = scene.pose.dcm_CN
    n_C = dcm_CN @ (-o_N)
    s_C = dcm_CN @ scene.sun.s_hat
    cx, cy = cam.principal_point_px
    fx, fy = cam.fx_px, cam.fy_px
    projected = abs(n_C[2]) >= _DIRECT_NZ_FRACTION * r_cam
    if projected:
        u_n, v_n = n_C[0] / n_C[2], n_C[1] / n_C[2]
        px_n = (cx + fx * u_n, cy + fy * v_n)
        px_int = (math.floor(px_n[0]), math.floor(px_n[1]))
        px_frac = (px_n[0] - px_int[0], px_n[1] - px_int[1])
    else:
        u_n = v_n = 0.0
        px_int = px_frac = (0.0, 0.0)
    coma = scene.comet.coma
    scale = solar_irradiance_W_m2_nm(scene.sun.r_h_au) / math.pi
    w = bin_weights(coma) if coma.bins else (0.0, 0.0, 0.0)
    jets = scene.comet.jets
    axes_C, cos_half, jet_w = np.zeros((0, 3)), np.zeros(0), 0.0
    if scene.effects.is_on("jets", False) and jets.strength > 0 and jets.sources and coma.bins:
        axes_N, cos_half = jet_axes_N(jets, scene.comet.nucleus.dcm_PN)
        axes_C = axes_N @ dcm_CN.T
        jet_w = jets.strength * w[0] * scale
    return FrameGeometry(
        width_px=cam.width_px,
        height_px=cam.height_px,
        c_px=(cx, cy),
        f_px=(fx, fy),
        n_C_km=n_C,
        s_C=s_C,
        projected=bool(projected),
        uv_n=(float(u_n), float(v_n)),
        px_n_int=(float(px_int[0]), float(px_int[1])),
        px_n_frac=(float(px_frac[0]), float(px_frac[1])),
        in_front=bool(n_C[2] > IN_FRONT_COS * r_cam),
        weights=(w[0] * scale, w[1] * scale, w[2] * scale),
        R_inner_km=R_in,
        R_max_km=coma.R_max_km,
        jet_axes_C=axes_C,
        jet_cos=cos_half,
        jet_weight=float(jet_w),
    )
