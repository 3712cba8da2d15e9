"""Coma reflectance and radiance along camera rays: the exact, closed-form renderer core.

I/F = Φ(α) · (W0 I0 + W1 I1 + W2 I2), L = I/F · E_sun(r_h)/π, with α = arccos(−ŝ·d)
constant along a ray (the Sun is at infinity), I_k summed over the ray's segments
(:mod:`renderer.ray_segments`) by the closed form (:mod:`renderer.coma_integral`), and
W_k the bin weights (:func:`renderer.coma_model.bin_weights`). Jets (:mod:`renderer.jets`)
add Φ(α) · strength · W0 · I0 over the parts of the segments inside each cone.

Assumptions and limitations: optically thin coma (no extinction of the nucleus or stars,
no multiple scattering); single phase function for all bins.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from renderer.coma_integral import column_integrals
from renderer.coma_model import bin_weights
from renderer.jets import jet_axes_N, jet_column_i0
from renderer.phase import phase_function
from renderer.radiometry import radiance_from_i_over_f
from renderer.ray_segments import RayGeometry, coma_segments, ray_geometry
from renderer.scene import Coma, Jets, Sun

__all__ = ["CameraInsideNucleusError", "column_moments", "coma_i_over_f", "coma_radiance"]

F64 = NDArray[np.float64]


class CameraInsideNucleusError(ValueError):
    """The camera is inside the nucleus's inner sphere, where no ray integral is defined."""


def _check_outside(o: F64, R_inner_km: float) -> None:
    r_cam = float(np.linalg.norm(o))
    if r_cam <= R_inner_km:
        raise CameraInsideNucleusError(
            f"camera at {r_cam:.6g} km from the nucleus centre is inside the nucleus's inner "
            f"sphere of radius {R_inner_km:.6g} km"
        )


def _moments_of_segments(g: RayGeometry, x_a: F64, x_z: F64) -> tuple[F64, F64, F64]:
    k = x_a.shape[1]
    i0, i1, i2 = column_integrals(
        np.repeat(g.b, k), x_a.ravel(), x_z.ravel(), np.repeat(g.gamma, k), np.repeat(g.delta, k)
    )
    n = g.b.shape[0]
    return (
        i0.reshape(n, k).sum(axis=1),
        i1.reshape(n, k).sum(axis=1),
        i2.reshape(n, k).sum(axis=1),
    )


def column_moments(
    o_N_km: F64,
    d_N: F64,
    s_hat_N: F64,
    R_inner_km: float,
    R_max_km: float | None = None,
    s_stop_km: F64 | None = None,
    shadow: bool = False,
) -> tuple[F64, F64, F64]:
    """(I0, I1, I2) per ray [km⁻¹], summed over the ray's lit, unoccluded segments."""
    o = np.asarray(o_N_km, dtype=np.float64)
    _check_outside(o, R_inner_km)
    g = ray_geometry(o, d_N, s_hat_N)
    x_a, x_z = coma_segments(g, R_inner_km, R_max_km, s_stop_km, shadow)
    return _moments_of_segments(g, x_a, x_z)


def coma_i_over_f(
    coma: Coma,
    sun: Sun,
    o_N_km: F64,
    d_N: F64,
    R_inner_km: float,
    s_stop_km: F64 | None = None,
    shadow: bool = False,
    *,
    jets: Jets | None = None,
    dcm_PN: F64 | None = None,
) -> F64:
    """The coma's I/F along each ray ``d_N`` (n, 3) from the camera at ``o_N_km``.

    ``jets`` (with the nucleus attitude ``dcm_PN``, N → P; identity if None) adds the
    jets' cones; None or strength 0 leaves the ambient coma.
    """
    d = np.asarray(d_N, dtype=np.float64).reshape(-1, 3)
    if not coma.bins or coma.activity == 0:
        return np.zeros(d.shape[0])
    o = np.asarray(o_N_km, dtype=np.float64)
    _check_outside(o, R_inner_km)
    g = ray_geometry(o, d, sun.s_hat)
    x_a, x_z = coma_segments(g, R_inner_km, coma.R_max_km, s_stop_km, shadow)
    i0, i1, i2 = _moments_of_segments(g, x_a, x_z)
    w0, w1, w2 = bin_weights(coma)
    column = w0 * i0 + w1 * i1 + w2 * i2
    if jets is not None and jets.strength > 0 and jets.sources:
        dcm = np.eye(3) if dcm_PN is None else np.asarray(dcm_PN, dtype=np.float64)
        axes_N, cos_half = jet_axes_N(jets, dcm)
        column = column + jets.strength * w0 * jet_column_i0(o, d, x_a, x_z, axes_N, cos_half)
    alpha = np.arccos(np.clip(-(d @ sun.s_hat), -1.0, 1.0))
    return phase_function(coma.phase, alpha) * column


def coma_radiance(
    coma: Coma,
    sun: Sun,
    o_N_km: F64,
    d_N: F64,
    R_inner_km: float,
    s_stop_km: F64 | None = None,
    shadow: bool = False,
    *,
    jets: Jets | None = None,
    dcm_PN: F64 | None = None,
) -> F64:
    """The coma's spectral radiance [W m⁻² sr⁻¹ nm⁻¹] along each ray (jets as in
    :func:`coma_i_over_f`)."""
    i_f = coma_i_over_f(
        coma, sun, o_N_km, d_N, R_inner_km, s_stop_km, shadow, jets=jets, dcm_PN=dcm_PN
    )
    return radiance_from_i_over_f(i_f, sun.r_h_au)
