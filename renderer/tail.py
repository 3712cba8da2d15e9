"""The dust tail at far range: Finson–Probstein syndynes and synchrones, as a sky-plane layer.

**Radiation pressure** (Burns, Lamy & Soter 1979, Icarus 40, 1, eq. 19): a grain of radius s
and bulk density ρ feels β_rp = F_rad / F_grav = 3 L☉ Q_pr / (16π G M☉ c ρ s)
≈ 5.7e-4 Q_pr / (ρ s) in SI, so it moves on a Kepler orbit about a Sun of reduced mass
μ(1 − β). **Finson & Probstein** (1968, ApJ 154, 327): a grain released with zero relative
speed from the nucleus a time τ ago sits now at r_g(β, τ) = K_{μ(1−β)}(τ) ∘ K_μ(−τ) [r_n, v_n]
(K_μ(t): the Kepler flow of duration t). Fixed β, varying τ: a *syndyne*; fixed τ, varying β:
a *synchrone*. The flow is the universal-variable solution (Curtis, *Orbital Mechanics for
Engineering Students*, Alg. 3.3–3.4; Stumpff functions), vectorised over (β, τ).

**Column density: shells on syndynes.** Grains of one β released at one instant with speed v
in all directions form a sphere of radius vτ; under a uniform acceleration it stays a sphere
centred on the zero-speed Finson–Probstein grain (the acceleration is the same for every
member). Projected, a shell of N grains has the surface density
N / (2π R √(R² − ρ²)) for ρ < R, and summing shells over a steady release
Q = 4π v C (grains/s) gives back exactly the coma's column πC/ρ when the shells are not
displaced. So the tail is computed as the *change* that radiation pressure makes to the
steady isotropic coma: ΔN = Σ_shells w [k(ξ − c_FP) − k(ξ − c_0)], k the annulus-averaged
projected-shell kernel, c_FP the shell centre on its syndyne, c_0 the nucleus. Near the
nucleus ΔN → 0 and the coma's closed form (its 1/r² law with K1, K2) stays the solution.

**Ejection speed** v = v₀ √β / √r_h (the β^½ law of dust-tail fits, e.g. Fulle 2004 in
*Comets II*); with it the sunward turn-around (apex) distance X = v² / (2 β g☉) =
v₀² r_h² / (2 μ r_h[au]) is the same for every size (3.0e4 km at 1 au for v₀ = 0.6 km/s).

**The join.** The coma is the inner solution for sky-plane distances ρ < ρ_J = f_J · X
(f_J = 0.1 by default: a shell of radius ρ_J is displaced by ρ_J/(4X) = 2.5 % of its
radius), the tail layer ΔN is added for ρ ≥ ρ_J. The seam is continuous to the size of ΔN
there (tests/test_tail.py checks < 5 %).

**Sky-plane grid.** The plane through the nucleus perpendicular to the camera → nucleus
line; axes e1 (the projected anti-solar direction) and e2 = n × e1; grains are projected
centrally from the camera, so the grid value is the column along the ray through that plane
point (perspective weights t² / cos ψ). A pixel maps to the grid by the homography
:meth:`TailMap.homography_grid_from_px`; a camera that only turns needs no new map.

Assumptions and limitations: steady production over the emission span (no r_h(t)
dependence of activity); each bin's cross-section and albedo as the coma has them, with β
spread log-uniformly over the bin's width (±½ decade) for the dynamics only; isotropic
release (the coma's K1, K2 asymmetry is kept as the coma model's, the tail redistributes the
isotropic part); a shell is projected as a disc about its centre's line of sight
(R ≪ camera distance); no nucleus shadow or occlusion of the tail; bins with β ≥ 1
(repelled by the Sun) are left out of the tail; the comet's heliocentric velocity comes from
:class:`TailConfig`'s orbit (the scene carries only the Sun direction and r_h); the layer is
zero while the camera is within ``3 ρ_J`` of the nucleus (close range: the coma and the
grains effect describe what the camera sees there).
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from astropy import constants as _const
from numpy.typing import ArrayLike, NDArray
from scipy.ndimage import map_coordinates

from renderer.phase import phase_function
from renderer.radiometry import solar_irradiance_W_m2_nm
from renderer.scene import Coma, DustBin, Scene, Sun

__all__ = [
    "AU_KM",
    "GM_SUN_KM3_S2",
    "HelioState",
    "TailCache",
    "TailConfig",
    "TailMap",
    "TailGeometryError",
    "apex_distance_km",
    "beta_rp",
    "fp_positions",
    "join_radius_km",
    "kepler_propagate",
    "nucleus_state",
    "syndyne",
    "synchrone",
    "tail_map",
    "tail_peak_radiance",
    "tail_radiance",
]

F64 = NDArray[np.float64]

GM_SUN_KM3_S2 = float(_const.GM_sun.value) * 1e-9  # IAU 2015 nominal GM☉
AU_KM = float(_const.au.value) * 1e-3
# 3 L☉ / (16π G M☉ c) [kg m⁻²]: Burns, Lamy & Soter (1979) eq. 19 with IAU 2015 L☉, GM☉
_BETA_COEFF_KG_M2 = (
    3.0 * float(_const.L_sun.value) / (16.0 * math.pi * float(_const.GM_sun.value) * _const.c.value)
)
_KEPLER_TOL = 1e-13
_NEAR_RANGE_JOINS = 3.0  # the layer is zero while the camera is within this many ρ_J


class TailGeometryError(ValueError):
    """A tail configuration or orbit that the Finson–Probstein model cannot take."""


@dataclass(frozen=True, slots=True)
class TailConfig:
    """Knobs of the tail layer (defaults: a 10-day history, a parabolic comet at perihelion).

    ``perihelion_au`` None: the comet is at perihelion now (q = r_h). ``orbit_normal_N``: the
    orbit's angular-momentum direction (made perpendicular to ŝ; it must not be along ŝ).
    ``budget_px``: a cached map is recomputed when reusing it would misplace tail structure
    at the grid's edge by more than this [px].
    """

    span_days: float = 10.0
    n_radii: int = 48  # shells per syndyne (log-spaced radii)
    n_beta_per_bin: int = 3
    ejection_speed_km_s: float = 0.6  # v₀: speed of a β = 1 grain at 1 au
    q_pr: float = 1.0
    eccentricity: float = 1.0
    perihelion_au: float | None = None
    orbit_normal_N: tuple[float, float, float] = (0.0, 0.0, 1.0)
    outbound: bool = True
    join_fraction: float = 0.1
    grid_px: int = 256
    grid_margin: float = 1.25
    budget_px: float = 0.5

    def __post_init__(self) -> None:
        if not (self.span_days > 0 and self.n_radii >= 4 and self.n_beta_per_bin >= 1):
            raise TailGeometryError(
                f"a tail needs span_days > 0, n_radii ≥ 4, n_beta_per_bin ≥ 1; got "
                f"{self.span_days}, {self.n_radii}, {self.n_beta_per_bin}"
            )
        if not (self.ejection_speed_km_s > 0 and 0 < self.join_fraction < 1):
            raise TailGeometryError(
                f"a tail needs ejection_speed_km_s > 0 and 0 < join_fraction < 1; got "
                f"{self.ejection_speed_km_s}, {self.join_fraction}"
            )
        if self.eccentricity < 0 or self.grid_px < 8:
            raise TailGeometryError(
                f"expected eccentricity ≥ 0 and grid_px ≥ 8, got {self.eccentricity}, "
                f"{self.grid_px}"
            )


@dataclass(frozen=True, slots=True)
class HelioState:
    """The nucleus's heliocentric position [km] and velocity [km/s], N axes."""

    r_N_km: F64
    v_N_km_s: F64


def beta_rp(radius_um: ArrayLike, bulk_density_kg_m3: ArrayLike, q_pr: float = 1.0) -> F64:
    """β_rp = 3 L☉ Q_pr / (16π G M☉ c ρ s) ≈ 5.7e-4 Q_pr / (ρ s), s the radius [m].

    >>> round(float(beta_rp(1.0, 1000.0)), 3)
    0.574
    """
    s_m = np.asarray(radius_um, dtype=np.float64) * 1e-6
    return _BETA_COEFF_KG_M2 * q_pr / (np.asarray(bulk_density_kg_m3, dtype=np.float64) * s_m)


def nucleus_state(scene: Scene, config: TailConfig = TailConfig()) -> HelioState:
    """Heliocentric state of the nucleus from ŝ, r_h and the configured Kepler orbit.

    r = −r_h ŝ; |v| from vis-viva with a = q / (1 − e); the flight-path angle from the true
    anomaly, cos ν = (p/r − 1)/e with p = q (1 + e) (Curtis eqs. 2.62, 2.72).
    """
    return _helio_state(scene.sun, config)


def _helio_state(sun: Sun, config: TailConfig) -> HelioState:
    s_hat = sun.s_hat
    r_km = sun.r_h_au * AU_KM
    q_km = r_km if config.perihelion_au is None else config.perihelion_au * AU_KM
    e = config.eccentricity
    if q_km > r_km * (1 + 1e-12):
        raise TailGeometryError(
            f"the comet at r_h = {sun.r_h_au} au cannot be inside its perihelion "
            f"q = {q_km / AU_KM} au"
        )
    p = q_km * (1.0 + e)
    h = math.sqrt(GM_SUN_KM3_S2 * p)
    cos_nu = 1.0 if e == 0 else float(np.clip((p / r_km - 1.0) / e, -1.0, 1.0))
    sin_nu = math.sqrt(max(0.0, 1.0 - cos_nu * cos_nu)) * (1.0 if config.outbound else -1.0)
    v_r = GM_SUN_KM3_S2 / h * e * sin_nu
    v_t = h / r_km
    r_hat = -s_hat
    n = np.asarray(config.orbit_normal_N, dtype=np.float64)
    n = n - (n @ r_hat) * r_hat
    if np.linalg.norm(n) < 1e-6:
        raise TailGeometryError(
            f"orbit_normal_N {config.orbit_normal_N} is along the Sun direction {s_hat}; "
            "expected a direction with a component perpendicular to it"
        )
    n /= np.linalg.norm(n)
    t_hat = np.cross(n, r_hat)
    return HelioState(r_N_km=r_hat * r_km, v_N_km_s=v_r * r_hat + v_t * t_hat)


def _stumpff(z: F64) -> tuple[F64, F64]:
    """Stumpff C(z), S(z), with series near z = 0 where the closed forms cancel."""
    c = np.empty_like(z)
    s = np.empty_like(z)
    small = np.abs(z) < 1e-3
    pos = (z > 0) & ~small
    neg = (z < 0) & ~small
    zs = z[small]
    c[small] = 0.5 - zs / 24.0 + zs * zs / 720.0 - zs**3 / 40320.0
    s[small] = 1.0 / 6.0 - zs / 120.0 + zs * zs / 5040.0 - zs**3 / 362880.0
    sq = np.sqrt(z[pos])
    c[pos] = (1.0 - np.cos(sq)) / z[pos]
    s[pos] = (sq - np.sin(sq)) / sq**3
    sq = np.sqrt(-z[neg])
    c[neg] = (np.cosh(sq) - 1.0) / (-z[neg])
    s[neg] = (np.sinh(sq) - sq) / sq**3
    return c, s


def kepler_propagate(r0: F64, v0: F64, dt_s: ArrayLike, mu: ArrayLike) -> tuple[F64, F64]:
    """Two-body flow for ``dt_s`` under ``mu`` [km³/s²]: (r, v) broadcast over (…, 3).

    Universal-variable Newton iteration and Lagrange f, g (Curtis Alg. 3.3–3.4). Hand-written
    because the vectorised, reduced-μ flow over thousands of (β, τ) is not in scipy.
    """
    dt = np.asarray(dt_s, dtype=np.float64)
    mu_a = np.asarray(mu, dtype=np.float64)
    shape = np.broadcast_shapes(r0.shape[:-1], v0.shape[:-1], dt.shape, mu_a.shape)
    r0 = np.broadcast_to(r0, (*shape, 3))
    v0 = np.broadcast_to(v0, (*shape, 3))
    dt = np.broadcast_to(dt, shape).ravel()
    mu_a = np.broadcast_to(mu_a, shape).ravel()
    r0f, v0f = r0.reshape(-1, 3), v0.reshape(-1, 3)
    r0n = np.linalg.norm(r0f, axis=1)
    vr0 = np.sum(r0f * v0f, axis=1) / r0n
    alpha = 2.0 / r0n - np.sum(v0f * v0f, axis=1) / mu_a
    smu = np.sqrt(mu_a)
    chi = smu * dt / r0n
    for _ in range(60):
        z = alpha * chi * chi
        c, s = _stumpff(z)
        f = r0n * vr0 / smu * chi * chi * c + (1 - alpha * r0n) * chi**3 * s + r0n * chi
        f -= smu * dt
        df = r0n * vr0 / smu * chi * (1 - z * s) + (1 - alpha * r0n) * chi * chi * c + r0n
        step = f / df
        chi = chi - step
        if np.all(np.abs(step) <= _KEPLER_TOL * np.maximum(np.abs(chi), 1.0)):
            break
    else:
        raise TailGeometryError(
            f"the universal Kepler iteration did not converge; largest step {np.abs(step).max()}"
        )
    z = alpha * chi * chi
    c, s = _stumpff(z)
    fl = 1.0 - chi * chi / r0n * c
    gl = dt - chi**3 * s / smu
    r = fl[:, None] * r0f + gl[:, None] * v0f
    rn = np.linalg.norm(r, axis=1)
    fd = smu / (rn * r0n) * (alpha * chi**3 * s - chi)
    gd = 1.0 - chi * chi / rn * c
    v = fd[:, None] * r0f + gd[:, None] * v0f
    return r.reshape(*shape, 3), v.reshape(*shape, 3)


def fp_positions(state: HelioState, beta: ArrayLike, tau_s: ArrayLike) -> F64:
    """Finson–Probstein grain positions now, relative to the nucleus [km], (…, 3).

    A grain of ``beta`` released ``tau_s`` ago at zero relative speed; β and τ broadcast.
    """
    b = np.asarray(beta, dtype=np.float64)
    tau = np.asarray(tau_s, dtype=np.float64)
    if np.any(b >= 1.0) or np.any(b < 0.0):
        raise TailGeometryError(f"expected 0 ≤ β < 1 (bound grains), got {b.min()}..{b.max()}")
    b, tau = np.broadcast_arrays(b, tau)
    r_e, v_e = kepler_propagate(state.r_N_km, state.v_N_km_s, -tau, GM_SUN_KM3_S2)
    r_g, _ = kepler_propagate(r_e, v_e, tau, GM_SUN_KM3_S2 * (1.0 - b))
    return r_g - state.r_N_km


def syndyne(state: HelioState, beta: float, tau_s: ArrayLike) -> F64:
    """Grains of one β released over the times ``tau_s`` ago: (n, 3) [km] from the nucleus."""
    return fp_positions(state, np.full(np.shape(tau_s), float(beta)), tau_s)


def synchrone(state: HelioState, tau_s: float, beta: ArrayLike) -> F64:
    """Grains of every β released at one time ``tau_s`` ago: (n, 3) [km] from the nucleus."""
    return fp_positions(state, beta, np.full(np.shape(beta), float(tau_s)))


def apex_distance_km(r_h_au: float, config: TailConfig = TailConfig()) -> float:
    """Sunward turn-around distance X = v² / (2 β g☉) = v₀² r_h² / (2 μ r_h[au]) [km]."""
    r_km = r_h_au * AU_KM
    return config.ejection_speed_km_s**2 * r_km * r_km / (2.0 * GM_SUN_KM3_S2 * r_h_au)


def join_radius_km(r_h_au: float, config: TailConfig = TailConfig()) -> float:
    """Sky-plane distance from the nucleus where the coma hands over to the tail layer."""
    return config.join_fraction * apex_distance_km(r_h_au, config)


def _thick_shell_column(rho: F64, r_in: F64, r_out: F64) -> F64:
    """Column [km⁻²] of one grain spread uniformly in radius over a shell R ∈ [r_in, r_out].

    ∫ dR / ((r_out − r_in) 2π R √(R² − ρ²)) over R > ρ, with ∫ dR/(R√(R² − ρ²)) =
    arcsec(R/ρ)/ρ: [asin(min(ρ/r_in, 1)) − asin(min(ρ/r_out, 1))] / (2π ρ (r_out − r_in)).
    Continuous in ρ (the thin shell's 1/√ rim is integrated out), finite at ρ = 0.
    """
    x = np.maximum(rho, 1e-9 * r_in)
    diff = np.arcsin(np.minimum(x / r_in, 1.0)) - np.arcsin(np.minimum(x / r_out, 1.0))
    return diff / (2.0 * math.pi * x * (r_out - r_in))


def _bin_betas(bin_: DustBin, n: int, q_pr: float) -> F64:
    """β of ``n`` log-uniform sub-sizes across the bin's ±½ decade (midpoints)."""
    edges = np.linspace(-0.5, 0.5, n + 1)
    radii = bin_.radius_um * 10.0 ** (0.5 * (edges[1:] + edges[:-1]))
    return beta_rp(radii, bin_.bulk_density_kg_m3, q_pr)


@dataclass(frozen=True, slots=True)
class TailMap:
    """The tail layer on its sky-plane grid, and the geometry it was computed for.

    ``column`` (n, n) float32: Σ_i p_i σ_i ΔN_i (dimensionless, I/F before Φ(α)) at grid
    node (row j2 along e2, column j1 along e1), node centres at −W + (j + ½)h, zero inside
    the join radius. ``radiance = E☉(r_h)/π · Φ(α) · column`` (:func:`tail_radiance`).
    """

    column: NDArray[np.float32]
    e1_N: F64
    e2_N: F64
    n_N: F64  # plane normal, nucleus → camera
    half_width_km: float
    join_radius_km: float
    camera_N_km: F64
    s_hat_N: F64
    r_h_au: float

    @property
    def cell_km(self) -> float:
        return 2.0 * self.half_width_km / self.column.shape[0]

    def homography_grid_from_px(self, scene: Scene) -> F64:
        """3×3 H: [j1 w, j2 w, w]ᵀ = H [u, v, 1]ᵀ maps a pixel to fractional grid indices.

        The ray through (u, v) from the scene's camera meets the map's plane where w > 0
        (w ≤ 0: the ray misses the plane; the layer is zero there).
        """
        o = scene.pose.r_C
        M = scene.pose.dcm_CN.T @ np.linalg.inv(scene.camera.K)  # d_N = M [u, v, 1]
        den = -(self.n_N @ M)  # −n·d > 0 where the ray goes towards the plane
        n_o = float(self.n_N @ o)
        h = self.cell_km
        shift = self.half_width_km - 0.5 * h
        rows = []
        for e in (self.e1_N, self.e2_N):
            num = -(float(e @ o) * (self.n_N @ M) - n_o * (e @ M))  # (e·P) · den
            rows.append((num + shift * den) / h)
        return np.stack([rows[0], rows[1], den])

    def stale_px(self, scene: Scene) -> float:
        """How far [px] reusing this map for ``scene`` may misplace structure at its edge.

        Parallax of structure a grid half-width off the plane for a change Δθ of the
        nucleus → camera direction, the perspective change of a range change, and the
        rotation of the tail for a change of the Sun direction; inf if r_h changed or the
        view no longer fits the grid.
        """
        o = scene.pose.r_C
        d_km = float(np.linalg.norm(o))
        if abs(scene.sun.r_h_au - self.r_h_au) > 1e-9 * self.r_h_au:
            return math.inf
        if _footprint_half_width_km(scene, self.n_N, d_km) > self.half_width_km:
            return math.inf
        d_theta = math.acos(float(np.clip(o @ self.n_N / d_km, -1.0, 1.0)))
        d_sun = math.acos(float(np.clip(scene.sun.s_hat @ self.s_hat_N, -1.0, 1.0)))
        d_old = float(np.linalg.norm(self.camera_N_km))
        w = self.half_width_km
        shift_km = w * (d_theta + d_sun) + w * (w / d_km) * abs(d_km - d_old) / d_km
        return shift_km / (d_km * scene.camera.ifov_rad)

    def sample(self, scene: Scene) -> F64:
        """The grid's column at every pixel of ``scene``'s camera (bilinear), (h, w)."""
        cam = scene.camera
        u, v = np.meshgrid(np.arange(cam.width_px, dtype=np.float64),
                           np.arange(cam.height_px, dtype=np.float64))
        a = np.stack([u.ravel(), v.ravel(), np.ones(u.size)])
        g = self.homography_grid_from_px(scene) @ a
        hit = g[2] > 0
        w = np.where(hit, g[2], 1.0)
        j1, j2 = g[0] / w, g[1] / w
        vals = map_coordinates(self.column.astype(np.float64), [j2, j1], order=1, cval=0.0)
        h = self.cell_km
        rho = np.hypot((j1 + 0.5) * h - self.half_width_km, (j2 + 0.5) * h - self.half_width_km)
        keep = hit & (rho >= self.join_radius_km)
        return np.where(keep, vals, 0.0).reshape(cam.height_px, cam.width_px)


def _footprint_half_width_km(scene: Scene, n_N: F64, d_km: float) -> float:
    """Largest distance from the nucleus at which a corner ray meets the plane [km]."""
    cam = scene.camera
    corners = np.array(
        [[0.0, 0.0, 1.0], [cam.width_px - 1, 0.0, 1.0],
         [0.0, cam.height_px - 1, 1.0], [cam.width_px - 1, cam.height_px - 1, 1.0]]
    )
    d_N = (np.linalg.inv(cam.K) @ corners.T).T @ scene.pose.dcm_CN
    o = scene.pose.r_C
    den = -(d_N @ n_N)
    if np.any(den <= 1e-6):
        return math.inf
    s = (o @ n_N) / den
    p = o + s[:, None] * d_N
    return float(np.max(np.linalg.norm(p, axis=1)))


def _plane_basis(scene: Scene) -> tuple[F64, F64, F64]:
    o = scene.pose.r_C
    n = o / np.linalg.norm(o)
    a = -scene.sun.s_hat
    e1 = a - (a @ n) * n
    if np.linalg.norm(e1) < 1e-9:  # Sun on the line of sight: any axis will do
        e1 = np.cross(n, [1.0, 0.0, 0.0] if abs(n[0]) < 0.9 else [0.0, 1.0, 0.0])
    e1 = e1 / np.linalg.norm(e1)
    return n, e1, np.cross(n, e1)


def _empty_map(scene: Scene, config: TailConfig, half_width: float, rho_j: float) -> TailMap:
    n, e1, e2 = _plane_basis(scene)
    return TailMap(
        np.zeros((config.grid_px, config.grid_px), np.float32), e1, e2, n, half_width, rho_j,
        scene.pose.r_C.copy(), scene.sun.s_hat.copy(), scene.sun.r_h_au,
    )


def _shells(
    scene: Scene, config: TailConfig, rho_j: float
) -> tuple[F64, F64, F64, F64, F64]:
    """Thick shells on every syndyne: FP centres [km from the nucleus], inner and outer radii
    [km] as (n, 2), weights Σ p σ N; and the radius edges with the summed weight of each
    thick shell (the undisplaced part). They depend on the coma, the Sun and the config
    only, not on the camera: cached (the Kepler propagation is most of a coarse map)."""
    if rho_j != join_radius_km(scene.sun.r_h_au, config):
        return _shells_uncached(scene.comet.coma, scene.sun, config, rho_j)
    return _shells_cached(scene.comet.coma, scene.sun, config)


@functools.lru_cache(maxsize=32)
def _shells_cached(
    coma: Coma, sun: Sun, config: TailConfig
) -> tuple[F64, F64, F64, F64, F64]:
    out = _shells_uncached(coma, sun, config, join_radius_km(sun.r_h_au, config))
    for a in out:
        a.setflags(write=False)
    return out


def _shells_uncached(
    coma: Coma, sun: Sun, config: TailConfig, rho_j: float
) -> tuple[F64, F64, F64, F64, F64]:
    state = _helio_state(sun, config)
    span_s = config.span_days * 86400.0
    v_scale = config.ejection_speed_km_s / math.sqrt(sun.r_h_au)
    syndynes = []
    for b in coma.bins:
        if b.C_km_inv == 0:
            continue
        betas = _bin_betas(b, config.n_beta_per_bin, config.q_pr)
        w = 4.0 * math.pi * b.C_km_inv * coma.activity / len(betas)
        w *= b.albedo * b.cross_section_km2
        syndynes += [(float(beta), v_scale * math.sqrt(beta), w) for beta in betas if beta < 1]
    r_lo = 0.5 * rho_j
    r_top = max((v * span_s for _, v, _ in syndynes), default=0.0)
    if r_top <= r_lo:
        return (np.zeros((0, 3)), np.zeros((0, 2)), np.zeros(0), np.zeros((0, 2)), np.zeros(0))
    edges = np.geomspace(r_lo, r_top, config.n_radii + 1)
    r_mid = np.sqrt(edges[1:] * edges[:-1])
    r_pairs = np.stack([edges[:-1], edges[1:]], axis=1)
    # shell weight Q Δτ = 4π v (C/n_β) ΔR / v: independent of the ejection speed
    d_r = np.diff(edges)
    static_w = np.zeros_like(r_mid)
    centres, radii, weights = [], [], []
    for beta, v, w in syndynes:
        k = r_mid <= v * span_s
        if not np.any(k):
            continue
        centres.append(fp_positions(state, np.full(int(k.sum()), beta), r_mid[k] / v))
        radii.append(r_pairs[k])
        weights.append(w * d_r[k])
        static_w[k] += w * d_r[k]
    return (np.concatenate(centres), np.concatenate(radii), np.concatenate(weights), r_pairs,
            static_w)


def tail_map(scene: Scene, config: TailConfig = TailConfig()) -> TailMap:
    """The tail layer's sky-plane map for ``scene`` (pure; see :class:`TailCache`)."""
    o = scene.pose.r_C
    d_km = float(np.linalg.norm(o))
    rho_j = join_radius_km(scene.sun.r_h_au, config)
    n, e1, e2 = _plane_basis(scene)
    foot = _footprint_half_width_km(scene, n, d_km)
    half_width = config.grid_margin * min(foot, 0.5 * d_km)
    if d_km < _NEAR_RANGE_JOINS * rho_j or not scene.comet.coma.bins:
        return _empty_map(scene, config, half_width, rho_j)
    centres, radii, weights, r_static, w_static = _shells(scene, config, rho_j)
    g = config.grid_px
    h = 2.0 * half_width / g
    axis = -half_width + (np.arange(g) + 0.5) * h
    x1, x2 = np.meshgrid(axis, axis)  # x1 along e1 (columns), x2 along e2 (rows)
    rho0 = np.hypot(x1, x2)
    # The undisplaced coma is radially symmetric on the plane: a 1-D profile, interpolated.
    prof_r = np.linspace(0.0, float(rho0.max()) + h, 4 * g)
    prof = w_static @ _thick_shell_column(prof_r[None], r_static[:, :1], r_static[:, 1:])
    column = -np.interp(rho0, prof_r, prof)
    if len(centres):
        # central projection from the camera onto the plane n·x = 0
        rel = o - centres
        t = (o @ n) / (rel @ n)
        p = o - t[:, None] * rel
        cos_psi = np.abs(rel @ n) / np.linalg.norm(rel, axis=1)
        p1, p2 = p @ e1, p @ e2
        r_img = radii * t[:, None]
        wt = weights * t * t / cos_psi
        for c1, c2, (r_in, r), w in zip(p1, p2, r_img, wt, strict=True):
            # only the shell's bounding box on the grid
            i0 = max(int((c2 - r + half_width) / h) - 1, 0)
            i1 = min(int((c2 + r + half_width) / h) + 2, g)
            j0 = max(int((c1 - r + half_width) / h) - 1, 0)
            j1 = min(int((c1 + r + half_width) / h) + 2, g)
            if i0 >= i1 or j0 >= j1:
                continue
            rho = np.hypot(axis[j0:j1][None, :] - c1, axis[i0:i1][:, None] - c2)
            column[i0:i1, j0:j1] += w * _thick_shell_column(rho, r_in, r)
    return TailMap(
        column.astype(np.float32), e1, e2, n, half_width, rho_j, o.copy(),
        scene.sun.s_hat.copy(), scene.sun.r_h_au,
    )


def tail_radiance(scene: Scene, tmap: TailMap) -> F64:
    """The tail layer's radiance [W m⁻² sr⁻¹ nm⁻¹] in ``scene``'s camera, (h, w); signed
    (radiation pressure removes dust sunward of the apex), to be added to the coma."""
    col = tmap.sample(scene)
    d_C = scene.camera.ray_directions_C().reshape(-1, 3)
    d_N = d_C @ scene.pose.dcm_CN
    alpha = np.arccos(np.clip(-(d_N @ scene.sun.s_hat), -1.0, 1.0))
    phi = phase_function(scene.comet.coma.phase, alpha).reshape(col.shape)
    return solar_irradiance_W_m2_nm(scene.sun.r_h_au) / math.pi * phi * col


_PEAK_SAFETY = 2.0  # the coarse map's peak times this bounds the full map's (tested)


def tail_peak_radiance(scene: Scene, config: TailConfig = TailConfig()) -> float:
    """An upper bound on |tail layer| in this frame [W m⁻² sr⁻¹ nm⁻¹], for the planner.

    Zero within ``3 ρ_J`` of the nucleus (the layer is off there by construction); otherwise
    the peak of a coarse map (48² grid, 16 shells per syndyne) over the frame times 2.
    """
    d_km = float(np.linalg.norm(scene.pose.r_C))
    if d_km < _NEAR_RANGE_JOINS * join_radius_km(scene.sun.r_h_au, config) or not (
        scene.comet.coma.bins
    ):
        return 0.0
    if field_within_join_radius(scene, config):
        return 0.0  # exact: TailMap.sample zeroes every pixel whose plane point is inside ρ_J
    coarse = TailConfig(**{**_config_dict(config), "grid_px": 48, "n_radii": 16})
    small = _small_camera_scene(scene, 64)
    lay = tail_radiance(small, tail_map(small, coarse))
    return _PEAK_SAFETY * float(np.max(np.abs(lay)))


def field_within_join_radius(scene: Scene, config: TailConfig = TailConfig()) -> bool:
    """Whether every pixel ray meets the tail map's sky plane inside the join radius, where
    :meth:`TailMap.sample` sets the layer to zero (so the whole frame's layer is zero).

    The pixel centres' plane points form a convex quadrilateral, whose farthest point from
    the nucleus is a corner (``_footprint_half_width_km``; inf if a corner ray misses the
    plane); a relative margin of 1e-6 covers the map's rounding of ρ.
    """
    o = scene.pose.r_C
    d_km = float(np.linalg.norm(o))
    n, _, _ = _plane_basis(scene)
    reach_km = _footprint_half_width_km(scene, n, d_km)
    return reach_km * (1.0 + 1e-6) < join_radius_km(scene.sun.r_h_au, config)


def _config_dict(config: TailConfig) -> dict[str, object]:
    return {f: getattr(config, f) for f in config.__dataclass_fields__}


def _small_camera_scene(scene: Scene, px: int) -> Scene:
    import dataclasses

    return dataclasses.replace(scene, camera=scene.camera.with_size(px, px))


@dataclass
class TailCache:
    """The last tail map, recomputed only when the geometry moved beyond the budget."""

    config: TailConfig = field(default_factory=TailConfig)
    refreshes: int = 0
    _map: TailMap | None = field(default=None, repr=False)

    def get(self, scene: Scene) -> TailMap:
        if self._map is None or self._map.stale_px(scene) > self.config.budget_px:
            self._map = tail_map(scene, self.config)
            self.refreshes += 1
        return self._map
