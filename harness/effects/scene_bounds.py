"""Upper bounds on what each layer of a scene can put into a pixel, from the scene alone.

The planner judges effects before anything is rendered, so these are cheap closed forms
that never underestimate (each says why):

- **coma**: I/F = Φ(α) Σ_i p_i σ_i ∫ ρ_i ds ≤ Φ_max · Σ_i p_i σ_i C_i a_i · π/b_min, where
  a_i = max over cosθ of (1 + K1 cosθ + K2 cos²θ) and ∫ ds/|p|² ≤ π/b over a whole line of
  impact parameter b (DESIGN.md §4 closed form with x from −∞ to ∞); b_min is the least
  impact parameter of a ray in the field, never below the inner sphere's radius.
- **nucleus**: Lommel–Seeliger 2μ0/(μ0 + μ) ≤ 2 and Lunar–Lambert L·LS + (1 − L)·1.5 μ0
  ≤ 2, so I/F ≤ 2 p · 10^(−0.4 β α); a pixel's mean radiance cannot exceed that, and an
  unresolved disc spreads at most the bounding sphere's solid angle times it over ≥ 1 px.
- **stars**: the brightest star in the field, its pixel-integrated Gaussian centred on a
  pixel (the largest fraction one pixel can get, erf(1/(2√2 σ))²).
- **nucleus shadow on the coma**: per pixel ray, the exact I0 = ∫ ds/|p|² over the ray's
  chord through the shadow cylinder (radius R_inner, anti-sunward half space), times the
  same Φ · Σ p σ C a factor. It ignores that the nucleus may end the ray first, so it only
  overestimates.

Field geometry is sampled on the image border plus the nucleus and ±Sun directions when
they fall inside: an angular distance to a point and Φ(α) (one minimum, at 53° for
Halley–Marcus; monotonic for Henyey–Greenstein) take their extremes over a connected field
on its border or at those interior points.

Assumptions and limitations: the camera is outside the inner sphere; the bounds are on the
ideal radiance image (the camera model's PSF and smear only lower a maximum).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import erf

from renderer.coma_model import bin_weights
from renderer.nucleus import bounding_radius_km, equivalent_radius_km
from renderer.phase import phase_function
from renderer.radiometry import radiance_from_i_over_f
from renderer.scene import Coma, Scene, min_angular_factor
from renderer.stars import ProjectedStars, project_stars

__all__ = [
    "FieldGeometry",
    "coma_peak_radiance",
    "field_geometry",
    "nucleus_peak_radiance",
    "shadow_radiance_bound",
    "star_peak_radiance",
]

F64 = NDArray[np.float64]


@dataclass(frozen=True, slots=True)
class FieldGeometry:
    """Where the nucleus is relative to the field and how big it looks."""

    range_km: float
    nucleus_xy_px: tuple[float, float] | None  # None: behind the camera
    nucleus_in_field: bool  # its bounding disc overlaps the image
    angle_to_field_rad: float  # from the nucleus centre to the nearest field ray (0 inside)
    bounding_diameter_px: float
    equivalent_diameter_px: float
    phase_max: float  # largest Φ(α) over the field's rays
    alpha_nucleus_rad: float  # phase angle at the nucleus


def _border_rays_C(scene: Scene, n: int = 64) -> F64:
    cam = scene.camera
    w, h = cam.width_px, cam.height_px
    t = np.linspace(0.0, 1.0, n)
    u = np.concatenate([t * (w - 1), t * (w - 1), np.zeros(n), np.full(n, w - 1.0)]) - 0.5
    v = np.concatenate([np.zeros(n), np.full(n, h - 1.0), t * (h - 1), t * (h - 1)])
    u = u + 0.5  # pixel centres; the half-pixel beyond is covered by the margin below
    cx, cy = cam.principal_point_px
    d = np.stack([(u - cx) / cam.fx_px, (v - cy) / cam.fy_px, np.ones_like(u)], axis=1)
    return d / np.linalg.norm(d, axis=1, keepdims=True)


def _project(scene: Scene, d_C: F64) -> tuple[float, float] | None:
    if d_C[2] <= 1e-9:
        return None
    cam = scene.camera
    cx, cy = cam.principal_point_px
    return cx + cam.fx_px * d_C[0] / d_C[2], cy + cam.fy_px * d_C[1] / d_C[2]


def _inside(scene: Scene, xy: tuple[float, float] | None, margin_px: float = 0.5) -> bool:
    if xy is None:
        return False
    cam = scene.camera
    return (
        -margin_px <= xy[0] <= cam.width_px - 1 + margin_px
        and -margin_px <= xy[1] <= cam.height_px - 1 + margin_px
    )


def field_geometry(scene: Scene) -> FieldGeometry:
    """The nucleus's place and size in the image and the field's largest phase function."""
    cam = scene.camera
    dcm_CN = scene.pose.dcm_CN
    r = scene.pose.r_C
    range_km = float(np.linalg.norm(r))
    centre_C = dcm_CN @ (-r / range_km)
    xy = _project(scene, centre_C)
    border = _border_rays_C(scene)
    # One pixel of margin: a field ray is at most a pixel's diagonal from a border sample.
    margin_rad = 1.5 * cam.ifov_rad
    inside = _inside(scene, xy)
    angle = 0.0 if inside else float(np.min(np.arccos(np.clip(border @ centre_C, -1, 1))))
    angle = max(angle - margin_rad, 0.0)
    r_b = bounding_radius_km(scene.comet.nucleus)
    r_eq = equivalent_radius_km(scene.comet.nucleus)
    theta_b = math.pi if range_km <= r_b else math.asin(r_b / range_km)
    theta_eq = math.pi if range_km <= r_eq else math.asin(r_eq / range_km)
    s_C = dcm_CN @ scene.sun.s_hat
    samples = [border]
    for extra in (s_C, -s_C):
        if _inside(scene, _project(scene, extra)):
            samples.append(extra[None, :])
    d_N = np.concatenate(samples) @ dcm_CN
    alpha = np.arccos(np.clip(-(d_N @ scene.sun.s_hat), -1.0, 1.0))
    phase_max = float(np.max(phase_function(scene.comet.coma.phase, alpha)))
    alpha_nuc = math.acos(float(np.clip(-(r / range_km) @ -scene.sun.s_hat, -1, 1)))
    return FieldGeometry(
        range_km=range_km,
        nucleus_xy_px=xy,
        nucleus_in_field=angle <= theta_b,
        angle_to_field_rad=angle,
        bounding_diameter_px=2.0 * theta_b / cam.ifov_rad,
        equivalent_diameter_px=2.0 * theta_eq / cam.ifov_rad,
        phase_max=phase_max,
        alpha_nucleus_rad=alpha_nuc,
    )


def _max_angular_factor(K1: float, K2: float) -> float:
    """max over cosθ ∈ [−1, 1] of 1 + K1 c + K2 c² (a quadratic: ends or vertex)."""
    return -min_angular_factor(-K1, -K2) + 2.0


def coma_weight_bound(coma: Coma) -> float:
    """Σ_i p_i σ_i C_i a_i · activity [km⁻¹] (module docstring)."""
    w0 = bin_weights(Coma(bins=(), activity=coma.activity))[0]
    for b in coma.bins:
        w0 += (
            b.albedo
            * b.cross_section_km2
            * b.C_km_inv
            * coma.activity
            * _max_angular_factor(b.K1, b.K2)
        )
    return w0


def coma_peak_radiance(scene: Scene, geom: FieldGeometry) -> float:
    """Upper bound of the coma's radiance in any pixel [W m⁻² sr⁻¹ nm⁻¹]."""
    coma = scene.comet.coma
    if not coma.bins or coma.activity == 0 or not scene.effects.is_on("coma"):
        return 0.0
    r_inner = equivalent_radius_km(scene.comet.nucleus)
    b_min = max(r_inner, geom.range_km * math.sin(min(geom.angle_to_field_rad, math.pi / 2)))
    i_f = geom.phase_max * coma_weight_bound(coma) * math.pi / b_min
    return float(radiance_from_i_over_f(i_f, scene.sun.r_h_au))


def nucleus_peak_radiance(scene: Scene, geom: FieldGeometry) -> float:
    """Upper bound of the nucleus's radiance in any pixel [W m⁻² sr⁻¹ nm⁻¹]."""
    nuc = scene.comet.nucleus
    if not scene.effects.is_on("nucleus") or not geom.nucleus_in_field:
        return 0.0
    phase = 10.0 ** (-0.4 * nuc.phase_coeff_mag_deg * math.degrees(geom.alpha_nucleus_rad))
    surface = float(radiance_from_i_over_f(2.0 * nuc.albedo * phase, scene.sun.r_h_au))
    omega_bound = math.pi * (geom.bounding_diameter_px / 2) ** 2  # [px²] of solid angle
    return surface * min(1.0, omega_bound)


def brightest_star(scene: Scene) -> tuple[ProjectedStars, float]:
    """The field's stars (aberration as the scene says) and the brightest's peak pixel
    radiance [W m⁻² sr⁻¹ nm⁻¹]."""
    stars = project_stars(scene)
    if not len(stars):
        return stars, 0.0
    cam = scene.camera
    frac = erf(0.5 / (math.sqrt(2.0) * scene.stars.psf_sigma_px)) ** 2
    peak = float(np.max(stars.irradiance_W_m2_nm)) / cam.ifov_rad**2 * frac
    return stars, peak


def star_peak_radiance(scene: Scene) -> float:
    return brightest_star(scene)[1]


def _clipped_column(x_a: F64, x_b: F64, b: F64, R: float) -> F64:
    """∫ dx / max(x² + b², R²) from x_a to x_b: the column with the density capped at the
    inner sphere's value (points of the chord inside it count as if on it, so this only
    overestimates). Antiderivative, odd in x, with h = √(R² − b²)⁺:
    sign(x)·[min(|x|, h)/R² + (atan(max(|x|, h)/b) − atan(h/b))/b], the difference of
    arctangents taken as one atan2 (stable for b → 0)."""
    h = np.sqrt(np.clip(R * R - b * b, 0.0, None))
    b_safe = np.maximum(b, 1e-12 * R)

    def f(x: F64) -> F64:
        ax = np.abs(x)
        u = np.maximum(ax, h)
        finite_u = np.where(np.isfinite(u), u, 0.0)
        tail = np.where(
            np.isfinite(u),
            np.arctan2(b_safe * (finite_u - h), b_safe * b_safe + finite_u * h),
            np.pi / 2 - np.arctan2(h, b_safe),
        )
        return np.sign(x) * (np.minimum(ax, h) / (R * R) + tail / b_safe)

    return f(x_b) - f(x_a)


def shadow_radiance_bound(scene: Scene) -> F64:
    """Per pixel, an upper bound of the coma radiance the nucleus shadow removes (h, w)."""
    cam = scene.camera
    coma = scene.comet.coma
    shape = (cam.height_px, cam.width_px)
    if not coma.bins or coma.activity == 0:
        return np.zeros(shape)
    o = scene.pose.r_C
    s_hat = scene.sun.s_hat
    R = equivalent_radius_km(scene.comet.nucleus)
    out = np.zeros(shape[0] * shape[1])
    # Only rays whose line passes within R of the shadow axis (the line through the
    # nucleus along ŝ) can cross the cylinder: |d·(ŝ × o)| ≤ R |d × ŝ|, tested in the
    # camera frame with the cached pixel rays (two dot products per pixel). Padded by
    # 1e-6 relative so no crossing ray is dropped; the others contribute exactly 0.
    d_C = cam.ray_directions_C().reshape(-1, 3)
    dcm_CN = scene.pose.dcm_CN
    # (einsum: OpenBLAS's matrix–vector product is ~10× slower on these (n, 3) arrays)
    dw = np.einsum("ij,j->i", d_C, dcm_CN @ np.cross(s_hat, o))
    ds_C = np.einsum("ij,j->i", d_C, dcm_CN @ s_hat)
    r_pad = R * (1.0 + 1e-6) + 1e-12 * float(np.linalg.norm(o))
    near_axis = np.flatnonzero(dw**2 <= r_pad**2 * np.clip(1.0 - ds_C**2, 0.0, None)
                               + 1e-24 * float(o @ o))
    if near_axis.size == 0:
        return out.reshape(shape)
    d = d_C[near_axis] @ dcm_CN
    # Chord through the infinite cylinder |p − (p·ŝ)ŝ| < R: a s² + 2 b s + c < 0.
    o_perp = o - (o @ s_hat) * s_hat
    d_perp = d - (d @ s_hat)[:, None] * s_hat
    a = np.einsum("ij,ij->i", d_perp, d_perp)
    bq = d_perp @ o_perp
    c = float(o_perp @ o_perp) - R * R
    ds = d @ s_hat
    os_ = float(o @ s_hat)
    t0 = d @ o
    with np.errstate(invalid="ignore", divide="ignore"):
        disc = bq * bq - a * c
        sq = np.sqrt(np.clip(disc, 0.0, None))
        along = a <= 1e-15  # ray parallel to the shadow axis: inside everywhere or nowhere
        s_lo = np.where(along, np.where(c < 0, -np.inf, np.nan), (-bq - sq) / a)
        s_hi = np.where(along, np.where(c < 0, np.inf, np.nan), (-bq + sq) / a)
        s_lo = np.where(along | (disc > 0), s_lo, np.nan)
        # Anti-sunward half space p·ŝ < 0, i.e. o·ŝ + s d·ŝ < 0.
        s_half = -os_ / np.where(ds != 0, ds, 1.0)
        level = np.inf if os_ < 0 else -np.inf  # ds = 0: dark everywhere or nowhere
        lo_h = np.where(ds < 0, s_half, -np.inf)
        hi_h = np.where(ds > 0, s_half, np.where(ds < 0, np.inf, level))
        lo = np.maximum(np.maximum(s_lo, lo_h), 0.0)
        hi = np.minimum(s_hi, hi_h)
        if coma.R_max_km is not None:
            b2 = np.clip(float(o @ o) - t0 * t0, 0.0, None)
            hi = np.minimum(hi, -t0 + np.sqrt(np.clip(coma.R_max_km**2 - b2, 0.0, None)))
    crosses = np.nan_to_num(hi, nan=-np.inf) > np.nan_to_num(lo, nan=np.inf)
    b = np.linalg.norm(np.cross(o, d), axis=1)
    i0 = np.zeros(d.shape[0])
    k = np.flatnonzero(crosses)
    if k.size:
        i0[k] = _clipped_column(lo[k] + t0[k], hi[k] + t0[k], b[k], R)
    alpha = np.arccos(np.clip(-(d @ s_hat), -1.0, 1.0))
    i_f = phase_function(coma.phase, alpha) * coma_weight_bound(coma) * i0
    out[near_axis] = radiance_from_i_over_f(i_f, scene.sun.r_h_au)
    return out.reshape(shape)
