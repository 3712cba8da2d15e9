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

import functools
import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.special import erf

from renderer.coma_model import bin_weights
from renderer.nucleus import bounding_radius_km, equivalent_radius_km
from renderer.phase import phase_function
from renderer.radiometry import (
    C_LIGHT_KM_S,
    radiance_from_i_over_f,
    solar_irradiance_W_m2_nm,
    vmag_to_irradiance_W_m2_nm,
)
from renderer.scene import CameraIntrinsics, Coma, Scene, StarField, min_angular_factor
from renderer.stars import (
    ProjectedStars,
    catalogue_for,
    project_stars,
    space_motion_directions_N,
)

__all__ = [
    "FieldGeometry",
    "StarBound",
    "StarTable",
    "brightest_star_in_cone",
    "field_cone_rad",
    "coma_peak_radiance",
    "field_geometry",
    "footprint_reach_bound_km",
    "nucleus_peak_radiance",
    "shadow_radiance_at",
    "shadow_radiance_bound",
    "expected_grains_upper_bound",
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
    return _border_rays_of(scene.camera, n)


@functools.lru_cache(maxsize=8)
def _border_rays_of(cam: CameraIntrinsics, n: int) -> F64:
    """Unit rays through pixel centres along the image border (static per camera)."""
    w, h = cam.width_px, cam.height_px
    t = np.linspace(0.0, 1.0, n)
    u = np.concatenate([t * (w - 1), t * (w - 1), np.zeros(n), np.full(n, w - 1.0)]) - 0.5
    v = np.concatenate([np.zeros(n), np.full(n, h - 1.0), t * (h - 1), t * (h - 1)])
    u = u + 0.5  # pixel centres; the half-pixel beyond is covered by the margin below
    cx, cy = cam.principal_point_px
    d = np.stack([(u - cx) / cam.fx_px, (v - cy) / cam.fy_px, np.ones_like(u)], axis=1)
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    d.setflags(write=False)
    return d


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


def _clip1(x: float) -> float:
    """``x`` clipped to [−1, 1] (a cosine's rounding), as np.clip does, without its cost."""
    return -1.0 if x < -1.0 else (1.0 if x > 1.0 else x)


def _angle_to_field(scene: Scene, u_C: F64, border: F64 | None = None) -> float:
    """A lower bound of the angle [rad] from the unit direction ``u_C`` to the nearest
    field ray (0 when it projects into the image)."""
    if _inside(scene, _project(scene, u_C)):
        return 0.0
    border = _border_rays_C(scene) if border is None else border
    # One pixel of margin: a field ray is at most a pixel's diagonal from a border sample.
    # (arccos decreases: the least angle is that of the largest cosine, one arccos)
    angle = float(np.arccos(_clip1(float((border @ u_C).max()))))
    return max(angle - 1.5 * scene.camera.ifov_rad, 0.0)


def field_geometry(scene: Scene) -> FieldGeometry:
    """The nucleus's place and size in the image and the field's largest phase function."""
    cam = scene.camera
    dcm_CN = scene.pose.dcm_CN
    r = scene.pose.r_C
    range_km = math.sqrt(float(r @ r))  # np.linalg.norm's own arithmetic for a vector
    centre_C = dcm_CN @ (-r / range_km)
    xy = _project(scene, centre_C)
    border = _border_rays_C(scene)
    angle = _angle_to_field(scene, centre_C, border)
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
    # Φ has one minimum (Halley–Marcus's table falls to 53° and rises after; HG is
    # monotonic), so its largest over the samples is at their least or largest α: two
    # arccos and two Φ instead of ~260 (α falls as the cosine rises)
    s_hat = scene.sun.s_hat
    cos_alpha = -(d_N @ s_hat)
    ends = np.array([_clip1(float(cos_alpha.max())), _clip1(float(cos_alpha.min()))])
    phase_max = float(phase_function(scene.comet.coma.phase, np.arccos(ends)).max())
    alpha_nuc = math.acos(_clip1(float(-(r / range_km) @ -s_hat)))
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


@functools.lru_cache(maxsize=8)
def _corner_half_angle_rad(cam: CameraIntrinsics) -> float:
    """The largest angle from the boresight to a corner pixel centre's ray (static)."""
    cx, cy = cam.principal_point_px
    return max(
        math.atan(math.hypot((u - cx) / cam.fx_px, (v - cy) / cam.fy_px))
        for u in (0.0, cam.width_px - 1.0) for v in (0.0, cam.height_px - 1.0)
    )


def footprint_reach_bound_km(scene: Scene) -> float:
    """An upper bound of renderer.tail's corner reach on its sky plane [km] (inf if none).

    The plane is normal to the line of sight through the nucleus, at range D, so a ray at
    angle φ from the direction to the nucleus meets it at D tan φ from the nucleus; a
    corner ray's φ is ≤ its angle to the boresight plus the boresight's to the nucleus
    (triangle inequality on the sphere; 1e-7 rad covers acos's rounding near 1).
    """
    r = scene.pose.r_C
    d_km = math.sqrt(float(r @ r))
    to_nucleus = -r / d_km
    cos_off = _clip1(float(scene.pose.dcm_CN[2] @ to_nucleus))
    phi = _corner_half_angle_rad(scene.camera) + math.acos(cos_off) + 1e-7
    return d_km * math.tan(phi) if phi < 1.5 else math.inf


def _max_angular_factor(K1: float, K2: float) -> float:
    """max over cosθ ∈ [−1, 1] of 1 + K1 c + K2 c² (a quadratic: ends or vertex)."""
    return -min_angular_factor(-K1, -K2) + 2.0


_WEIGHT_BOUNDS: dict[int, tuple[Coma, float]] = {}


def coma_weight_bound(coma: Coma) -> float:
    """Σ_i p_i σ_i C_i a_i · activity [km⁻¹] (module docstring); kept per coma object (a
    loop asks for the same one several times a tick)."""
    hit = _WEIGHT_BOUNDS.get(id(coma))
    if hit is not None and hit[0] is coma:
        return hit[1]
    w0 = _coma_weight_bound(coma)
    if len(_WEIGHT_BOUNDS) >= 16:
        _WEIGHT_BOUNDS.pop(next(iter(_WEIGHT_BOUNDS)))
    _WEIGHT_BOUNDS[id(coma)] = (coma, w0)
    return w0


def _coma_weight_bound(coma: Coma) -> float:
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
    peak = float(np.max(stars.irradiance_W_m2_nm)) / cam.ifov_rad**2 * _centred_fraction(scene)
    return stars, peak


def _centred_fraction(scene: Scene) -> float:
    """The largest share of a star's flux one pixel can get: its Gaussian centred on it."""
    return float(erf(0.5 / (math.sqrt(2.0) * scene.stars.psf_sigma_px)) ** 2)


@dataclass(frozen=True, slots=True)
class StarTable:
    """A star field's catalogue brightest first: directions at the epoch (N, before
    aberration) and irradiances, for :func:`brightest_star_in_cone`."""

    u_N: F64  # (3, n): a row per axis (one (3,)·(3, n) product is the fast layout)
    vmag: F64  # (n,) ascending
    irradiance_W_m2_nm: F64  # (n,) descending

    def within(self, axis_N: F64, radius_rad: float) -> StarTable:
        """The stars within ``radius_rad`` of ``axis_N`` (the same order)."""
        keep = axis_N @ self.u_N >= math.cos(min(radius_rad, math.pi))
        return StarTable(np.ascontiguousarray(self.u_N[:, keep]), self.vmag[keep],
                         self.irradiance_W_m2_nm[keep])

    @staticmethod
    def of(stars: StarField) -> StarTable:
        cat = catalogue_for(stars).brighter_than(stars.mag_limit)
        order = np.argsort(cat.vmag, kind="stable")
        u = np.ascontiguousarray(space_motion_directions_N(cat, stars.epoch_jyear)[order].T)
        vmag = np.asarray(cat.vmag, dtype=np.float64)[order]
        return StarTable(u, vmag, vmag_to_irradiance_W_m2_nm(vmag, stars.wavelength_nm))


@dataclass(frozen=True, slots=True)
class StarBound:
    """The stars a bound counts: how many, the brightest's V and its peak pixel radiance."""

    n_stars: int
    brightest_vmag: float
    peak_radiance: float  # [W m⁻² sr⁻¹ nm⁻¹]


def field_cone_rad(scene: Scene) -> float:
    """Half-angle of the cone about the boresight that holds every star the field (and
    project_stars' PSF margin) can show: through the image's farthest corner, plus the
    4 σ px margin (≤ 4σ/f rad: the gnomonic projection stretches angles by ≥ 1) and the
    aberration |v|/c (to first order: 1 % spare)."""
    cam = scene.camera
    cx, cy = cam.principal_point_px
    t_corner = math.hypot(max(cx + 0.5, cam.width_px - 0.5 - cx) / cam.fx_px,
                          max(cy + 0.5, cam.height_px - 0.5 - cy) / cam.fy_px)
    v = float(np.linalg.norm(scene.pose.v_CN_N_km_s)) if scene.effects.is_on("aberration") \
        else 0.0
    margin = (4.0 * scene.stars.psf_sigma_px + 1.0) / min(cam.fx_px, cam.fy_px)
    return math.atan(t_corner) + margin + 1.01 * v / C_LIGHT_KM_S


def brightest_star_in_cone(scene: Scene, table: StarTable) -> StarBound:
    """An upper bound of :func:`brightest_star`'s peak from one pass over ``table``: the
    brightest star within :func:`field_cone_rad` of the boresight (a star the field shows
    is in that cone, so the brightest of them is at least as bright as the field's)."""
    cam = scene.camera
    half = field_cone_rad(scene)
    inside = scene.pose.dcm_CN[2] @ table.u_N >= math.cos(min(half, math.pi))
    n = int(np.count_nonzero(inside))
    if n == 0:
        return StarBound(0, math.inf, 0.0)
    first = int(np.argmax(inside))  # the table is brightest first
    peak = float(table.irradiance_W_m2_nm[first]) / cam.ifov_rad**2 * _centred_fraction(scene)
    return StarBound(n, float(table.vmag[first]), peak)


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


def _near_axis_pixels(
    scene: Scene, w_C: F64, s_C: F64, r_pad: float, eps: float
) -> NDArray[np.intp]:
    """Flat indices of the pixels whose ray may pass within ``r_pad`` of the shadow axis,
    found row by row without touching the other pixels.

    The test (d·w)² ≤ r²(|d|² − (d·ŝ)²) + ε|d|² is homogeneous of degree 2 in d, so with
    the unnormalised ray e = (x, y, 1) of a row y it is a quadratic in x, A x² + B x + C ≤
    0: its solution (an interval, or the line minus one) is found per row in closed form
    and widened by two pixels on each side, which covers the roots' rounding; the caller's
    exact chord then gives 0 to every ray that does not cross.
    """
    cam = scene.camera
    w, h = cam.width_px, cam.height_px
    cx, cy = cam.principal_point_px
    y = (np.arange(h, dtype=np.float64) - cy) / cam.fy_px
    r2 = r_pad * r_pad
    a1 = w_C[1] * y + w_C[2]
    b1 = s_C[1] * y + s_C[2]
    A = w_C[0] ** 2 - r2 * (1.0 - s_C[0] ** 2) - eps
    B = 2.0 * (w_C[0] * a1 + r2 * s_C[0] * b1)
    C = a1 * a1 - r2 * (y * y + 1.0 - b1 * b1) - eps * (y * y + 1.0)
    x_lo = (-0.5 - cx) / cam.fx_px
    x_hi = (w - 0.5 - cx) / cam.fx_px
    pad = 2.0 / cam.fx_px
    # Per row, [lo1, hi1] ∪ [lo2, hi2] in x (empty when hi < lo).
    inf = np.inf
    lo1 = np.full(h, inf)
    hi1 = np.full(h, -inf)
    lo2 = np.full(h, inf)
    hi2 = np.full(h, -inf)
    disc = B * B - 4.0 * A * C
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(np.clip(disc, 0.0, None))
        q = -0.5 * (B + np.where(B >= 0.0, sq, -sq))
        scale = abs(A) + np.abs(B) + np.abs(C)
        if abs(A) > 1e-12 * float(np.max(scale)):
            r_a = q / A
            r_b = np.where(q != 0.0, C / q, r_a)
            lo, hi = np.minimum(r_a, r_b), np.maximum(r_a, r_b)
            real = disc >= 0.0
            if A > 0:  # inside the roots
                lo1 = np.where(real, lo - pad, inf)
                hi1 = np.where(real, hi + pad, -inf)
            else:  # outside the roots (everywhere without real ones)
                lo1 = np.full(h, -inf)
                hi1 = np.where(real, lo + pad, inf)
                lo2 = np.where(real, hi - pad, inf)
                hi2 = np.full(h, inf)
        else:  # (nearly) linear in x: the roots are ill-conditioned, take whole rows
            lo1 = np.full(h, -inf)
            hi1 = np.full(h, inf)
    mark = np.zeros((h, w), dtype=bool)
    for lo, hi in ((lo1, hi1), (lo2, hi2)):
        lo = np.clip(lo, x_lo, x_hi)
        hi = np.clip(hi, x_lo, x_hi)
        u0 = np.clip(np.floor(cx + cam.fx_px * lo), 0, w).astype(np.intp)
        u1 = np.clip(np.ceil(cx + cam.fx_px * hi) + 1, 0, w).astype(np.intp)
        for row in np.flatnonzero(hi >= lo):
            mark[row, u0[row]:u1[row]] = True
    return np.flatnonzero(mark)


def shadow_radiance_bound(scene: Scene, preselect: bool = True) -> F64:
    """Per pixel, an upper bound of the coma radiance the nucleus shadow removes (h, w).

    ``preselect`` finds the rays that can come within R of the shadow axis row by row
    (:func:`_near_axis_pixels`); False tests every pixel (the check of that shortcut)."""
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
    # nucleus along ŝ) can cross the cylinder: |d·(ŝ × o)| ≤ R |d × ŝ|, padded by 1e-6
    # relative so no crossing ray is dropped; the others contribute exactly 0.
    dcm_CN = scene.pose.dcm_CN
    w_C = dcm_CN @ np.cross(s_hat, o)
    s_C = dcm_CN @ s_hat
    r_pad = R * (1.0 + 1e-6) + 1e-12 * float(np.linalg.norm(o))
    eps = 1e-24 * float(o @ o)
    if preselect:
        near_axis = _near_axis_pixels(scene, w_C, s_C, r_pad, eps)
    else:
        d_all = cam.ray_directions_C().reshape(-1, 3)
        dw, ds_C = d_all @ w_C, d_all @ s_C
        near_axis = np.flatnonzero(dw**2 <= r_pad**2 * np.clip(1.0 - ds_C**2, 0.0, None) + eps)
    if near_axis.size == 0:
        return out.reshape(shape)
    out[near_axis] = _shadow_radiance_rays(scene, near_axis)
    return out.reshape(shape)


def _shadow_radiance_rays(scene: Scene, pixels: NDArray[np.intp]) -> F64:
    """:func:`shadow_radiance_bound` at the flat indices ``pixels`` (array arithmetic)."""
    coma = scene.comet.coma
    o = scene.pose.r_C
    s_hat = scene.sun.s_hat
    R = equivalent_radius_km(scene.comet.nucleus)
    d = scene.camera.ray_directions_C().reshape(-1, 3)[pixels] @ scene.pose.dcm_CN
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
        # bq² − a c as a R² − |o⊥ × d⊥|² (equal; without the cancellation of two terms
        # ~ a |o|² when the camera is far from the axis, so a ray at a time agrees with it)
        disc = a * (R * R) - np.einsum("ij,ij->i", *(np.cross(o_perp, d_perp),) * 2)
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
    return np.asarray(radiance_from_i_over_f(i_f, scene.sun.r_h_au), dtype=np.float64)


def shadow_radiance_at(scene: Scene, pixels: NDArray[np.intp]) -> F64:
    """:func:`shadow_radiance_bound` at the flat pixel indices ``pixels`` only, ray by ray
    in scalar arithmetic (a handful of rays costs microseconds, where the array code's
    fixed cost is ~0.3 ms): the same formulas, so the same values to rounding (≤ 1e-12
    relative, tested). The largest of them is a lower bound of the frame's largest, which
    is what proves the shadow over a budget (EffectPlanner)."""
    coma = scene.comet.coma
    out = np.zeros(len(pixels))
    if not coma.bins or coma.activity == 0 or not len(pixels):
        return out
    o_v = scene.pose.r_C
    s_v = scene.sun.s_hat
    R = equivalent_radius_km(scene.comet.nucleus)
    d_all = scene.camera.ray_directions_C().reshape(-1, 3)[pixels] @ scene.pose.dcm_CN
    os_ = float(o_v @ s_v)
    o_perp = o_v - os_ * s_v
    c = float(o_perp @ o_perp) - R * R
    oo = float(o_v @ o_v)
    o, s_hat, op = o_v.tolist(), s_v.tolist(), o_perp.tolist()
    r_max = coma.R_max_km
    i0 = [_ray_shadow_column(d, o, s_hat, op, c, os_, oo, R, r_max) for d in d_all.tolist()]
    alpha = np.arccos(np.clip(-(d_all @ s_v), -1.0, 1.0))
    i_f = phase_function(coma.phase, alpha) * coma_weight_bound(coma) * np.asarray(i0)
    out[:] = radiance_from_i_over_f(i_f, scene.sun.r_h_au)
    return out


def _ray_shadow_column(
    d: list[float], o: list[float], s_hat: list[float], o_perp: list[float], c: float,
    os_: float, oo: float,
    R: float, r_max: float | None,
) -> float:
    """One ray's I0 of :func:`shadow_radiance_bound` (its chord through the shadow
    cylinder's anti-sunward half, within R_max, of the capped column), 0 if none."""
    dx, dy, dz = d
    ds = dx * s_hat[0] + dy * s_hat[1] + dz * s_hat[2]
    p = (dx - ds * s_hat[0], dy - ds * s_hat[1], dz - ds * s_hat[2])
    a = p[0] * p[0] + p[1] * p[1] + p[2] * p[2]
    bq = p[0] * o_perp[0] + p[1] * o_perp[1] + p[2] * o_perp[2]
    t0 = dx * o[0] + dy * o[1] + dz * o[2]
    if a <= 1e-15:  # parallel to the shadow axis: inside everywhere or nowhere
        if c >= 0:
            return 0.0
        s_lo, s_hi = -math.inf, math.inf
    else:
        qx = o_perp[1] * p[2] - o_perp[2] * p[1]
        qy = o_perp[2] * p[0] - o_perp[0] * p[2]
        qz = o_perp[0] * p[1] - o_perp[1] * p[0]
        disc = a * (R * R) - (qx * qx + qy * qy + qz * qz)  # as the array code
        if not disc > 0:
            return 0.0
        sq = math.sqrt(disc)
        s_lo, s_hi = (-bq - sq) / a, (-bq + sq) / a
    if ds < 0:
        lo_h, hi_h = -os_ / ds, math.inf
    elif ds > 0:
        lo_h, hi_h = -math.inf, -os_ / ds
    else:
        lo_h, hi_h = -math.inf, (math.inf if os_ < 0 else -math.inf)
    lo = max(s_lo, lo_h, 0.0)
    hi = min(s_hi, hi_h)
    if r_max is not None:
        b2 = max(oo - t0 * t0, 0.0)
        hi = min(hi, -t0 + math.sqrt(max(r_max * r_max - b2, 0.0)))
    if not hi > lo:
        return 0.0
    cx = o[1] * dz - o[2] * dy
    cy = o[2] * dx - o[0] * dz
    cz = o[0] * dy - o[1] * dx
    b = math.sqrt(cx * cx + cy * cy + cz * cz)
    h = math.sqrt(max(R * R - b * b, 0.0))
    b_safe = max(b, 1e-12 * R)

    def f(x: float) -> float:
        ax = abs(x)
        u = max(ax, h)
        if math.isfinite(u):
            tail = math.atan2(b_safe * (u - h), b_safe * b_safe + u * h)
        else:
            tail = math.pi / 2 - math.atan2(h, b_safe)
        return ((x > 0) - (x < 0)) * (min(ax, h) / (R * R) + tail / b_safe)

    return f(hi + t0) - f(lo + t0)


def expected_grains_upper_bound(
    scene: Scene, exposure_s: float, noise_radiance: float, geom: FieldGeometry
) -> float:
    """A closed-form upper bound of the expected resolved grains in the frame
    (``renderer.grains.expected_grains_per_bin``'s Λ = Σ_i ∫dΩ ∫ ρ_i s² ds), from the range
    alone.

    Every factor is bounded: a grain's brightest pixel is ≤ its unsmeared one, so its
    resolved range is ≤ s_A,i = √(a_i / (Ω_px L_n)) with a_i = E☉ Φ_max p_i σ_i / π, and
    a streak longer than a pixel lowers it to s_A² / s_streak where s_streak = v⊥ t / ifov
    exceeds s_A (renderer.grains.resolved_range_km), with v⊥ ≥ |v| sin θ, θ the angle
    from the velocity (or its opposite) to the field (the range only falls as v⊥ grows,
    so the least v⊥ bounds it); the sampler stops at half the range r: S_i = min(s_i,
    r/2); along the ray |p| ≥ r − s, so ρ_i ≤ C_i a'_i / (r − s)² (a'_i the angular
    factor's maximum) and ∫₀^S s²/(r − s)² ds ≤ S³ / (3 (r − S)²); the field's solid
    angle is ≤ its tangent-plane area (dΩ = dx dy / (1 + x² + y²)^{3/2}).
    """
    coma = scene.comet.coma
    if not coma.bins or coma.activity == 0:
        return 0.0
    cam = scene.camera
    area = (cam.width_px / cam.fx_px) * (cam.height_px / cam.fy_px)  # tangent-plane [sr]
    r = geom.range_km
    omega_px = cam.ifov_rad**2
    e = solar_irradiance_W_m2_nm(scene.sun.r_h_au) / math.pi
    v_N = np.asarray(scene.pose.v_CN_N_km_s, dtype=np.float64)
    speed = float(np.linalg.norm(v_N))
    theta = 0.0
    if speed > 0:  # v⊥ vanishes towards +v and −v
        v_C = scene.pose.dcm_CN @ (v_N / speed)
        theta = min(_angle_to_field(scene, v_C), _angle_to_field(scene, -v_C))
    s_streak = speed * math.sin(min(theta, math.pi / 2)) * exposure_s / cam.ifov_rad
    total = 0.0
    for albedo, xs_km2, rho_c in _grain_bin_constants(coma):
        a = e * geom.phase_max * albedo * xs_km2
        s_a = math.sqrt(a / (omega_px * noise_radiance))
        s_res = s_a if s_a >= s_streak else s_a * s_a / s_streak
        s_max = min(s_res, 0.5 * r)
        total += area * rho_c * s_max**3 / (3.0 * (r - s_max) ** 2)
    return total


_GRAIN_BINS: dict[int, tuple[Coma, tuple[tuple[float, float, float], ...]]] = {}


def _grain_bin_constants(coma: Coma) -> tuple[tuple[float, float, float], ...]:
    """Per bin (albedo, cross-section [km²], activity·C·a_max [km⁻¹]) for
    :func:`expected_grains_upper_bound`, kept per coma object (the same every tick)."""
    hit = _GRAIN_BINS.get(id(coma))
    if hit is not None and hit[0] is coma:
        return hit[1]
    consts = tuple(
        (float(b.albedo), float(b.cross_section_km2),
         coma.activity * b.C_km_inv * _max_angular_factor(b.K1, b.K2))
        for b in coma.bins
    )
    if len(_GRAIN_BINS) >= 16:
        _GRAIN_BINS.pop(next(iter(_GRAIN_BINS)))
    _GRAIN_BINS[id(coma)] = (coma, consts)
    return consts
