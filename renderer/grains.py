"""Individual dust grains near the camera: sampled from the coma model, drawn as streaks.

**Brightness.** A grain of cross-section σ and geometric albedo p at distance s, phase angle
α, sends the irradiance E_g = E☉(r_h) Φ(α) p σ / (π s²) to the camera — the coma's
I/F = Φ(α) Σ p σ N (DESIGN.md §4) for a column of one grain, N = 1/(s² Ω). Moving at
v⊥ across the line of sight during the exposure t, it draws a streak of v⊥ t / (s·ifov)
pixels, so its brightest pixel holds the radiance E_g / (Ω · max(1, streak length)).

**Resolved range.** With a pixel noise L_n [W m⁻² sr⁻¹ nm⁻¹] a grain is resolved while
that peak radiance ≥ L_n: a = E☉ Φ p σ / π, s_A = √(a / (Ω L_n)) if the grain stays within a
pixel there (s_A ≥ v⊥ t / ifov), otherwise s_B = a·ifov / (Ω v⊥ t L_n) (the two meet where
the streak is one pixel long). The expected number in a frame is the dust model's integral
over the view pyramid, Λ_i = ∫ dΩ ∫_{s_min}^{s_max,i(u)} ρ_i(o + s u) s² ds, computed by
Gauss–Legendre quadrature in the pyramid's tangent-plane coordinates (dΩ = dx dy /
(1 + x² + y²)^{3/2}) and in s. Counts per frame are Poisson(Λ_i); positions are drawn by
rejection from the same integrand (uniform solid angle × s² proposal, accepted with
ρ/ρ_max and s < s_max(u)).

**Streaks.** The grains are at rest in N (their ≲ 0.1–1 km/s outflow ≪ the fly-by speed);
the camera moves at ``v_rel`` during the exposure, so a grain's camera-frame position is
dcm_CN (p − o − v τ), τ ∈ [−t/2, t/2]. Each streak is sampled at ≤ ½-pixel steps in time,
each sample carrying E_g(τ)/n of the exposure-mean irradiance, and is splatted with the
stars' PSF (:func:`renderer.psf.splat_gaussian`).

Assumptions and limitations: the camera is focused at infinity and defocus of near grains is
not modelled (their blur circle, D/s, exceeds a pixel inside ~D/ifov ≈ 0.8 km for NAVCAM), so
near grains are brighter per pixel here than on a real detector: an upper bound on the
contamination, the conservative side for DPU tests; grains in the nucleus shadow are lit;
the camera's own rotation during the exposure is the camera model's smear; grains beyond
half the camera's distance to the nucleus are not sampled (that far, they are the coma).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.optimize import brentq

from renderer.coma_model import density
from renderer.nucleus import equivalent_radius_km
from renderer.phase import phase_function
from renderer.psf import splat_gaussian
from renderer.radiometry import solar_irradiance_W_m2_nm
from renderer.scene import Scene

__all__ = [
    "GrainConfig",
    "GrainSample",
    "GrainStreaks",
    "expected_grains_in_frame",
    "expected_grains_per_bin",
    "grain_peak_radiance",
    "grain_streaks",
    "render_grains",
    "resolved_range_km",
    "sample_grains",
]

F64 = NDArray[np.float64]
_MAX_DEPTH_FRACTION = 0.5  # grains are sampled out to this fraction of the nucleus distance
_MAX_SUBSAMPLES = 4096


@dataclass(frozen=True, slots=True)
class GrainConfig:
    """Exposure, detector noise and sampling knobs of the grains effect.

    ``noise_radiance``: one pixel's noise σ in radiance units [W m⁻² sr⁻¹ nm⁻¹] for this
    exposure (the camera model's σ_e / (electrons per radiance·s · t)). ``v_rel_N_km_s``:
    the camera's velocity relative to the grains (None: the scene pose's velocity).
    """

    exposure_s: float = 0.01
    noise_radiance: float = 3e-7
    v_rel_N_km_s: tuple[float, float, float] | None = None
    s_min_km: float = 1e-3
    seed: int = 0
    n_quad: int = 16

    def __post_init__(self) -> None:
        if not (self.exposure_s > 0 and self.noise_radiance > 0 and self.s_min_km > 0):
            raise ValueError(
                f"grains need exposure_s > 0, noise_radiance > 0, s_min_km > 0; got "
                f"{self.exposure_s}, {self.noise_radiance}, {self.s_min_km}"
            )


@dataclass(frozen=True, slots=True)
class GrainSample:
    """Sampled grains: frame index, bin index, position [km, N] and distance [km] at
    mid-exposure."""

    frame: NDArray[np.int64]
    bin_index: NDArray[np.int64]
    r_N_km: F64
    s_km: F64

    def __len__(self) -> int:
        return int(self.frame.size)


@dataclass(frozen=True, slots=True)
class GrainStreaks:
    """Grain streaks in the image: per grain the pixel positions at the start and end of the
    exposure (NaN where behind the camera) and its exposure-mean irradiance; per time
    sample its pixel position, irradiance share [W m⁻² nm⁻¹] and grain index."""

    x0_px: F64
    y0_px: F64
    x1_px: F64
    y1_px: F64
    irradiance_W_m2_nm: F64
    sample_x_px: F64
    sample_y_px: F64
    sample_irradiance_W_m2_nm: F64
    sample_grain: NDArray[np.int64]

    @staticmethod
    def empty() -> GrainStreaks:
        z = np.zeros(0)
        return GrainStreaks(z, z, z, z, z, z, z, z, np.zeros(0, dtype=np.int64))


def _v_rel(scene: Scene, v_rel: tuple[float, float, float] | None) -> F64:
    return np.asarray(scene.pose.v_CN_N_km_s if v_rel is None else v_rel, dtype=np.float64)


def _brightness_km2(scene: Scene, u_N: F64) -> F64:
    """a_i(u) = E☉ Φ(α) p_i σ_i / π [W m⁻² nm⁻¹ km²], (n_bins, n_dirs)."""
    alpha = np.arccos(np.clip(-(u_N @ scene.sun.s_hat), -1.0, 1.0))
    phi = phase_function(scene.comet.coma.phase, alpha)
    e = solar_irradiance_W_m2_nm(scene.sun.r_h_au) / math.pi
    ps = np.array([b.albedo * b.cross_section_km2 for b in scene.comet.coma.bins])
    return e * ps[:, None] * phi[None, :]


def resolved_range_km(
    brightness_km2: F64, v_perp_km_s: F64, exposure_s: float, ifov_rad: float, noise: float
) -> F64:
    """Distance [km] out to which a grain's brightest pixel stays above ``noise``."""
    omega = ifov_rad * ifov_rad
    s_a = np.sqrt(brightness_km2 / (omega * noise))
    s_streak = v_perp_km_s * exposure_s / ifov_rad
    with np.errstate(divide="ignore"):
        s_b = brightness_km2 * ifov_rad / (omega * np.maximum(v_perp_km_s, 1e-300) * exposure_s
                                           * noise)
    return np.where(s_a >= s_streak, s_a, s_b)


def _pyramid_nodes(scene: Scene, n: int) -> tuple[F64, F64]:
    """Gauss–Legendre directions over the frame (unit, N frame) and their solid angles."""
    cam = scene.camera
    cx, cy = cam.principal_point_px
    xg, wx = np.polynomial.legendre.leggauss(n)
    x_lo, x_hi = (-0.5 - cx) / cam.fx_px, (cam.width_px - 0.5 - cx) / cam.fx_px
    y_lo, y_hi = (-0.5 - cy) / cam.fy_px, (cam.height_px - 0.5 - cy) / cam.fy_px
    x = 0.5 * (x_hi - x_lo) * xg + 0.5 * (x_hi + x_lo)
    y = 0.5 * (y_hi - y_lo) * xg + 0.5 * (y_hi + y_lo)
    X, Y = np.meshgrid(x, y)
    W = np.outer(wx, wx) * 0.25 * (x_hi - x_lo) * (y_hi - y_lo)
    q = 1.0 + X * X + Y * Y
    d_C = np.stack([X, Y, np.ones_like(X)], axis=-1).reshape(-1, 3) / np.sqrt(q).reshape(-1, 1)
    return d_C @ scene.pose.dcm_CN, (W / q**1.5).ravel()


def _s_limits(scene: Scene, config: GrainConfig, u_N: F64) -> F64:
    """s_max,i(u) [km], (n_bins, n_dirs), capped at half the distance to the nucleus."""
    v = _v_rel(scene, config.v_rel_N_km_s)
    v_perp = np.linalg.norm(v[None] - (u_N @ v)[:, None] * u_N, axis=1)
    s = resolved_range_km(
        _brightness_km2(scene, u_N), v_perp[None], config.exposure_s, scene.camera.ifov_rad,
        config.noise_radiance,
    )
    return np.minimum(s, _MAX_DEPTH_FRACTION * float(np.linalg.norm(scene.pose.r_C)))


def _density(scene: Scene, i: int, p_N: F64) -> F64:
    b = scene.comet.coma.bins[i]
    rho = density(b, p_N, scene.sun.s_hat, scene.comet.coma.activity)
    r = np.linalg.norm(p_N, axis=-1)
    out = r < equivalent_radius_km(scene.comet.nucleus)
    if scene.comet.coma.R_max_km is not None:
        out |= r > scene.comet.coma.R_max_km
    return np.where(out, 0.0, rho)


def expected_grains_per_bin(scene: Scene, config: GrainConfig) -> F64:
    """Λ_i: expected resolved grains of each bin in one frame (the view-pyramid integral)."""
    bins = scene.comet.coma.bins
    if not bins or scene.comet.coma.activity == 0:
        return np.zeros(len(bins))
    u, w_omega = _pyramid_nodes(scene, config.n_quad)
    s_max = _s_limits(scene, config, u)
    sg, ws = np.polynomial.legendre.leggauss(config.n_quad)
    out = np.zeros(len(bins))
    o = scene.pose.r_C
    for i in range(len(bins)):
        lo = config.s_min_km
        hi = np.maximum(s_max[i], lo)
        s = 0.5 * (hi - lo)[:, None] * sg[None] + 0.5 * (hi + lo)[:, None]  # (dirs, nodes)
        rho = _density(scene, i, o + s[..., None] * u[:, None, :])
        inner = np.sum(rho * s * s * ws[None], axis=1) * 0.5 * (hi - lo)
        out[i] = float(np.sum(inner * w_omega))
    return out


def expected_grains_in_frame(
    scene: Scene,
    exposure_s: float,
    noise_radiance: float,
    v_rel_N_km_s: tuple[float, float, float] | None = None,
) -> float:
    """Expected number of grains above one pixel's noise in this frame (for the planner)."""
    cfg = GrainConfig(exposure_s=exposure_s, noise_radiance=noise_radiance,
                      v_rel_N_km_s=v_rel_N_km_s)
    return float(np.sum(expected_grains_per_bin(scene, cfg)))


def grain_peak_radiance(
    scene: Scene,
    exposure_s: float,
    noise_radiance: float,
    p_exceed: float = 0.01,
    v_rel_N_km_s: tuple[float, float, float] | None = None,
) -> float:
    """Peak pixel radiance [W m⁻² sr⁻¹ nm⁻¹] that any grain exceeds in this frame with
    probability ``p_exceed``: the level L with Λ(L) = −ln(1 − p) (grains brighter than L are
    Poisson with mean Λ(L), the pyramid integral with L as the threshold). Returns a level
    below ``noise_radiance`` when grains are unlikely to be resolved at all."""
    if not 0 < p_exceed < 1:
        raise ValueError(f"expected 0 < p_exceed < 1, got {p_exceed}")
    target = -math.log1p(-p_exceed)

    def excess(log_l: float) -> float:
        n = expected_grains_in_frame(scene, exposure_s, math.exp(log_l), v_rel_N_km_s)
        return math.log(max(n, 1e-300)) - math.log(target)

    lo, hi = math.log(noise_radiance) - 60.0, math.log(noise_radiance) + 60.0
    if excess(lo) <= 0:
        return 0.0
    if excess(hi) >= 0:
        return math.exp(hi)
    return math.exp(brentq(excess, lo, hi, xtol=1e-3))


def sample_grains(
    scene: Scene, config: GrainConfig, rng: np.random.Generator, n_frames: int = 1
) -> GrainSample:
    """Resolved grains of ``n_frames`` independent frames of this scene (seeded by ``rng``).

    Counts per frame and bin are Poisson(Λ_i); positions are drawn separately by rejection
    from ρ_i s² within s_max,i(u), so many frames cost one vectorised draw.
    """
    cam = scene.camera
    lam = expected_grains_per_bin(scene, config)
    counts = rng.poisson(lam[None, :], size=(n_frames, lam.size))
    o = scene.pose.r_C
    cx, cy = cam.principal_point_px
    x_lo, x_hi = (-0.5 - cx) / cam.fx_px, (cam.width_px - 0.5 - cx) / cam.fx_px
    y_lo, y_hi = (-0.5 - cy) / cam.fy_px, (cam.height_px - 0.5 - cy) / cam.fy_px
    mx2 = 0.0 if x_lo < 0.0 < x_hi else min(x_lo * x_lo, x_hi * x_hi)
    my2 = 0.0 if y_lo < 0.0 < y_hi else min(y_lo * y_lo, y_hi * y_hi)
    q_min = 1.0 + mx2 + my2  # where the solid angle per dx dy is largest
    frames, bins_idx, points = [], [], []
    u_grid, _ = _pyramid_nodes(scene, 33)
    s_cap = _s_limits(scene, config, u_grid)
    for i in range(lam.size):
        need = int(counts[:, i].sum())
        if need == 0:
            continue
        s_top = 1.05 * float(s_cap[i].max())
        lo = config.s_min_km
        if s_top <= lo:
            continue
        r_near = max(float(np.linalg.norm(o)) - s_top, 1e-9)
        b = scene.comet.coma.bins[i]
        rho_max = (scene.comet.coma.activity * b.C_km_inv / r_near**2
                   * (1.0 + abs(b.K1) + max(b.K2, 0.0)))
        got: list[F64] = []
        n_got = 0
        while n_got < need:
            m = max(4 * (need - n_got), 1024)
            x = rng.uniform(x_lo, x_hi, m)
            y = rng.uniform(y_lo, y_hi, m)
            q = 1.0 + x * x + y * y
            keep = rng.random(m) < (q_min / q) ** 1.5
            d_C = np.stack([x, y, np.ones(m)], axis=1)[keep] / np.sqrt(q[keep])[:, None]
            u = d_C @ scene.pose.dcm_CN
            s = np.cbrt(lo**3 + rng.random(u.shape[0]) * (s_top**3 - lo**3))
            p = o + s[:, None] * u
            ok = s < _s_limits(scene, config, u)[i]
            ok &= rng.random(u.shape[0]) * rho_max < _density(scene, i, p)
            got.append(p[ok])
            n_got += int(ok.sum())
        pts = np.concatenate(got)[:need]
        frames.append(np.repeat(np.arange(n_frames), counts[:, i]))
        bins_idx.append(np.full(need, i))
        points.append(pts)
    if not points:
        z = np.zeros(0, dtype=np.int64)
        return GrainSample(z, z, np.zeros((0, 3)), np.zeros(0))
    r = np.concatenate(points)
    return GrainSample(
        np.concatenate(frames), np.concatenate(bins_idx), r, np.linalg.norm(r - o, axis=1)
    )


def grain_streaks(scene: Scene, grains: GrainSample, config: GrainConfig) -> GrainStreaks:
    """The grains' motion-blurred streaks during the exposure (one frame's grains)."""
    if len(grains) == 0:
        return GrainStreaks.empty()
    cam = scene.camera
    K, dcm = cam.K, scene.pose.dcm_CN
    v = _v_rel(scene, config.v_rel_N_km_s)
    t = config.exposure_s
    rel0 = grains.r_N_km - scene.pose.r_C  # grain − camera at mid-exposure

    def project(rel_N: F64) -> tuple[F64, F64, F64]:
        p_C = rel_N @ dcm.T
        z = p_C[..., 2]
        zs = np.where(z > 1e-12, z, np.nan)
        return K[0, 0] * p_C[..., 0] / zs + K[0, 2], K[1, 1] * p_C[..., 1] / zs + K[1, 2], z

    x0, y0, _ = project(rel0 + 0.5 * t * v)  # τ = −t/2: camera at o − v t/2
    x1, y1, _ = project(rel0 - 0.5 * t * v)
    span = np.hypot(x1 - x0, y1 - y0)
    span = np.where(np.isfinite(span), span, 2.0 * (cam.width_px + cam.height_px))
    n_sub = np.clip(np.ceil(span / 0.5).astype(np.int64), 1, _MAX_SUBSAMPLES)
    gi = np.repeat(np.arange(len(grains)), n_sub)
    k = np.arange(gi.size) - np.repeat(np.cumsum(n_sub) - n_sub, n_sub)
    tau = ((k + 0.5) / n_sub[gi] - 0.5) * t
    rel = rel0[gi] - tau[:, None] * v
    sx, sy, z = project(rel)
    dist = np.linalg.norm(rel, axis=1)
    u = rel / dist[:, None]
    a = _brightness_km2(scene, u)[grains.bin_index[gi], np.arange(gi.size)]
    irr = a / (dist * dist) / n_sub[gi]
    m = 8.0
    inside = (z > 0) & (sx > -m) & (sx < cam.width_px - 1 + m) & (sy > -m)
    inside &= sy < cam.height_px - 1 + m
    total = np.bincount(gi[inside], weights=irr[inside], minlength=len(grains))
    return GrainStreaks(
        x0, y0, x1, y1, total, sx[inside], sy[inside], irr[inside], gi[inside]
    )


def render_grains(scene: Scene, streaks: GrainStreaks, image: F64) -> None:
    """Add the streaks to a radiance image [W m⁻² sr⁻¹ nm⁻¹] in place (stars' PSF)."""
    if streaks.sample_x_px.size == 0:
        return
    ifov = scene.camera.ifov_rad
    splat_gaussian(
        image, streaks.sample_x_px, streaks.sample_y_px,
        streaks.sample_irradiance_W_m2_nm / (ifov * ifov), scene.stars.psf_sigma_px,
    )
