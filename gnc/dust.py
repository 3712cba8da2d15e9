"""Dust impacts on the spacecraft: Poisson arrivals, shield geometry, angular impulses.

Rate of impacts of bin *i* (DESIGN.md §7): λ_i(t) = A_eff(t) · ρ_i(r(t)) · |v_rel|, with the
coma density of the renderer's model (DESIGN.md §4; one definition, renderer.dust_density)

    ρ_i(p) = C_i / |p|² · (1 + K1_i cosθ + K2_i cos²θ),  cosθ = p̂·ŝ,  R_nucleus ≤ |p| ≤ R_max

and A_eff = Σ_panels A · max(0, n̂_B · v̂_BN_B), the shield area presented to the flow (the
grains are at rest in N to within their ~0.1–1 km/s outflow, ≪ v_rel). Arrivals are a
non-homogeneous Poisson process (Ross, *Simulation*, §5.5): per tick the expected count is
the trapezoid integral of λ, the count is Poisson, and the times follow the linear rate
across the tick. An impact at the point r_B (from the centre of mass) delivers the momentum
p = β m v_grain/sc = −β m v_BN and the angular impulse ΔL = r_B × p (β: momentum
enhancement by ejecta, ≥ 1). Masses are log-uniform within ±spread/2 dex of the bin's mass.

Closed-form fluence of a straight-line fly-by (integrating ρ along the line, the column
integrals of DESIGN.md §4 with β = bB, δ = V over s ∈ (−∞, ∞)):

    N_i = A_eff · (C_i/b) · [π + 2 K1_i B + (π/2) K2_i (B² + V²)]

Assumptions and limitations: grains hit only the shield panels (no hits on the bus or the
solar arrays), each panel is flat and fully exposed (no shadowing between panels); the
impulse is applied at the impact point's position relative to the centre of mass with no
torque from ejecta asymmetry beyond β; time within a tick follows a linear rate.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from gnc.dynamics import AngularImpulse, SpacecraftParams
from gnc.frames import dcm_from_quat
from gnc.timebase import NS_PER_S
from gnc.trajectory import StraightLineFlyby
from renderer.dust_density import BinLaw, edcm_density_km3, min_angular_factor
from renderer.scene import Coma

__all__ = [
    "GrainBin",
    "ShieldPanel",
    "DEFAULT_SHIELD",
    "DustImpactParams",
    "DustImpact",
    "DustImpactGenerator",
    "coma_density_km3",
    "grain_bins",
    "effective_area_m2",
    "impact_rate_per_s",
    "angular_impulse_N_m_s",
    "flyby_fluence",
    "expected_impacts_on_line",
    "integrated_impacts",
    "scripted_kick",
]

_M2_TO_KM2 = 1e-6

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class GrainBin:
    """One grain-size bin: the coma density law and the grain mass (:func:`grain_bins` makes
    them from the renderer's ``DustBin``: ``C_km_inv`` scaled by the activity, ``mass_kg``
    from radius and bulk density)."""

    C_km_inv: float  # [grains km⁻¹]: ρ = C/|p|² grains km⁻³ with |p| in km
    K1: float
    K2: float
    mass_kg: float  # [kg] median mass
    radius_um: float  # [µm] for reporting
    mass_spread_dex: float = 0.0  # full width of the log-uniform mass distribution [dex]

    def __post_init__(self) -> None:
        if self.C_km_inv < 0 or self.mass_kg <= 0 or self.mass_spread_dex < 0:
            raise ValueError(
                f"a grain bin needs C_km_inv ≥ 0, mass_kg > 0, spread ≥ 0; got "
                f"{self.C_km_inv}, {self.mass_kg}, {self.mass_spread_dex}"
            )
        if min_angular_factor(self.K1, self.K2) < -1e-12:
            raise ValueError(
                f"1 + K1 cosθ + K2 cos²θ must be ≥ 0 for all θ; got K1={self.K1}, K2={self.K2}"
            )

    @property
    def mean_mass_kg(self) -> float:
        """Mean of the log-uniform distribution: m₀ (10^(w/2) − 10^(−w/2)) / (w ln 10)."""
        w = self.mass_spread_dex
        if w == 0:
            return self.mass_kg
        return self.mass_kg * (10 ** (w / 2) - 10 ** (-w / 2)) / (w * math.log(10))


@dataclass(frozen=True, slots=True)
class ShieldPanel:
    """A flat rectangular shield panel: centre (from the centre of mass), outward normal,
    one in-plane axis (the other is normal × axis) and half-widths."""

    centre_B_m: Vec3
    normal_B: Vec3
    axis_u_B: Vec3
    half_width_u_m: float
    half_width_v_m: float

    def __post_init__(self) -> None:
        n = np.asarray(self.normal_B, dtype=np.float64)
        u = np.asarray(self.axis_u_B, dtype=np.float64)
        if abs(np.linalg.norm(n) - 1) > 1e-9 or abs(np.linalg.norm(u) - 1) > 1e-9:
            raise ValueError(f"normal_B and axis_u_B must be unit vectors; got {n}, {u}")
        if abs(float(n @ u)) > 1e-9:
            raise ValueError(f"axis_u_B must lie in the panel plane; n·u = {n @ u:.3g}")

    @property
    def area_m2(self) -> float:
        return 4.0 * self.half_width_u_m * self.half_width_v_m


# A Whipple shield on the −x_B face, 1.8 m × 1.5 m, 1 m ahead of the centre of mass with a
# few-cm lateral offset (a realistic CoM misalignment, which makes ⟨ΔL⟩ non-zero). With the
# default camera mounting (+z_B boresight) and guidance roll (+y_C along r × v), −x_B is the
# ram direction at closest approach, where the dust flux peaks.
DEFAULT_SHIELD: tuple[ShieldPanel, ...] = (
    ShieldPanel((-1.0, 0.03, -0.02), (-1.0, 0.0, 0.0), (0.0, 1.0, 0.0), 0.9, 0.75),
)


@dataclass(frozen=True, slots=True)
class DustImpactParams:
    bins: tuple[GrainBin, ...]
    panels: tuple[ShieldPanel, ...] = DEFAULT_SHIELD
    beta: float = 1.0  # momentum enhancement factor
    R_nucleus_km: float = 0.0
    R_max_km: float | None = None

    def __post_init__(self) -> None:
        if self.beta < 1.0:
            raise ValueError(f"momentum enhancement β must be ≥ 1, got {self.beta}")


@dataclass(frozen=True, slots=True)
class DustImpact:
    """One sampled impact (output message)."""

    t_ns: int  # [ns]
    bin_index: int
    mass_kg: float  # [kg]
    point_B_m: Vec3  # [m] from the centre of mass
    dL_B_N_m_s: Vec3  # [N m s]

    def as_impulse(self) -> AngularImpulse:
        return AngularImpulse(self.t_ns, self.dL_B_N_m_s)


def coma_density_km3(
    bins: Sequence[GrainBin], r_N_km: ArrayLike, s_hat_N: ArrayLike,
    R_nucleus_km: float = 0.0, R_max_km: float | None = None,
) -> NDArray[np.float64]:
    """ρ_i at positions (…, 3) [grains km⁻³] → (…, n_bins): the coma's density law
    (renderer.dust_density, DESIGN.md §4) for the impact model's bins."""
    return edcm_density_km3(BinLaw.of(bins), r_N_km, s_hat_N, R_nucleus_km, R_max_km)


def grain_bins(coma: Coma) -> tuple[GrainBin, ...]:
    """The renderer coma's bins as impact-model bins: C scaled by the coma's activity, the
    mass from the radius and the bulk density (``DustBin.mass_kg``)."""
    return tuple(
        GrainBin(
            C_km_inv=b.C_km_inv * coma.activity,
            K1=b.K1,
            K2=b.K2,
            mass_kg=b.mass_kg,
            radius_um=b.radius_um,
        )
        for b in coma.bins
    )


def effective_area_m2(panels: Sequence[ShieldPanel], v_hat_B: ArrayLike) -> NDArray[np.float64]:
    """Area of each panel presented to the flow, A max(0, n̂·v̂) [m²] → (…, n_panels)."""
    v = np.asarray(v_hat_B, dtype=np.float64)
    n = np.array([p.normal_B for p in panels])
    a = np.array([p.area_m2 for p in panels])
    return a * np.maximum(0.0, v @ n.T)


def impact_rate_per_s(
    params: DustImpactParams, r_BN_N: ArrayLike, v_BN_N: ArrayLike, dcm_BN: ArrayLike,
    s_hat_N: ArrayLike,
) -> NDArray[np.float64]:
    """λ_i = A_eff ρ_i |v| [1/s] → (…, n_bins); vectorised over leading axes."""
    v = np.asarray(v_BN_N, dtype=np.float64)
    speed = np.linalg.norm(v, axis=-1)
    v_hat_B = np.einsum("...ij,...j->...i", np.asarray(dcm_BN, dtype=np.float64), v)
    v_hat_B = v_hat_B / speed[..., None]
    area = np.sum(effective_area_m2(params.panels, v_hat_B), axis=-1)
    rho = coma_density_km3(params.bins, r_BN_N, s_hat_N, params.R_nucleus_km, params.R_max_km)
    return rho * (area * _M2_TO_KM2 * speed)[..., None]


def angular_impulse_N_m_s(
    point_B_m: ArrayLike, v_BN_B_km_s: ArrayLike, mass_kg: ArrayLike, beta: float
) -> NDArray[np.float64]:
    """ΔL = r × (β m (−v_BN)) [N m s]; the grain's velocity relative to the spacecraft is
    −v_BN. (…, 3) inputs."""
    p = -beta * np.asarray(mass_kg)[..., None] * np.asarray(v_BN_B_km_s) * 1e3
    return np.cross(np.asarray(point_B_m, dtype=np.float64), p)


def flyby_fluence(grain: GrainBin, flyby: StraightLineFlyby, area_m2: float) -> float:
    """Expected impacts over a whole straight-line fly-by, (C/b)[π + 2K1 B + (π/2)K2(B²+V²)]
    times the (constant) effective area."""
    B, V, b = flyby.sun_B, flyby.sun_V, flyby.miss_km
    bracket = math.pi + 2 * grain.K1 * B + 0.5 * math.pi * grain.K2 * (B * B + V * V)
    return area_m2 * _M2_TO_KM2 * grain.C_km_inv / b * bracket


def _column_antiderivative(s: NDArray[np.float64], b: float, B: float, V: float,
                           K1: float, K2: float) -> NDArray[np.float64]:
    """∫ ρ/C ds along the line p = b b̂ + s v̂ (DESIGN.md §4 with β = bB, δ = V)."""
    r2 = s * s + b * b
    r = np.sqrt(r2)
    at = np.arctan2(s, b)
    beta = b * B
    f0 = at / b
    f1 = beta * s / (b * b * r) - V / r
    f2 = (beta * beta * (s / (2 * b * b * r2) + at / (2 * b**3)) - beta * V / r2
          + V * V * (-s / (2 * r2) + at / (2 * b)))
    return f0 + K1 * f1 + K2 * f2


def expected_impacts_on_line(
    grain: GrainBin, flyby: StraightLineFlyby, area_m2: float, t0_s: float, t1_s: float
) -> float:
    """Expected impacts between t0 and t1 of a straight-line fly-by (closed form)."""
    s = flyby.v_rel_km_s * (np.array([t0_s, t1_s]) - flyby.t_ca_s)
    F = _column_antiderivative(s, flyby.miss_km, flyby.sun_B, flyby.sun_V, grain.K1, grain.K2)
    return float(area_m2 * _M2_TO_KM2 * grain.C_km_inv * (F[1] - F[0]))


def integrated_impacts(
    params: DustImpactParams, t_s: ArrayLike, r_BN_N: ArrayLike, v_BN_N: ArrayLike,
    dcm_BN: ArrayLike, s_hat_N: ArrayLike,
) -> NDArray[np.float64]:
    """Trapezoid integral of λ_i over each interval of a sampled trajectory → (M−1, n_bins).

    This is the expected count per tick the generator draws from; summed it is the
    expected count over the trajectory (accurate when λ is smooth on the grid).
    """
    lam = impact_rate_per_s(params, r_BN_N, v_BN_N, dcm_BN, s_hat_N)
    dt = np.diff(np.asarray(t_s, dtype=np.float64))
    return 0.5 * (lam[1:] + lam[:-1]) * dt[:, None]


def _linear_rate_times(rng: np.random.Generator, lam0: float, lam1: float, n: int) -> NDArray:
    """n fractions x ∈ [0, 1] with density ∝ λ0 + (λ1 − λ0) x (inverse CDF, a quadratic)."""
    u = rng.random(n)
    a = lam1 - lam0
    if abs(a) < 1e-12 * max(lam0, lam1, 1e-300):
        return u
    total = lam0 + 0.5 * a
    # solve ½ a x² + λ0 x = u·total with the cancellation-free root
    disc = np.sqrt(lam0 * lam0 + 2.0 * a * u * total)
    return 2.0 * u * total / (lam0 + disc)


@dataclass
class DustImpactGenerator:
    """Samples dust impacts tick by tick (a Basilisk-style module).

    ``reset(t_ns, r, v, q_BN)`` stores the starting state; ``update(t_ns, r, v, q_BN)``
    returns the impacts in (t_prev, t_ns], each with its time, mass, point and ΔL.
    """

    params: DustImpactParams
    s_hat_N: Vec3
    rng: np.random.Generator
    _t_ns: int = field(init=False, default=0)
    _lam: NDArray[np.float64] = field(init=False, repr=False)

    def _rate(self, r: ArrayLike, v: ArrayLike, q_BN: ArrayLike) -> NDArray[np.float64]:
        return impact_rate_per_s(self.params, r, v, dcm_from_quat(q_BN), self.s_hat_N)

    def reset(self, t_ns: int, r_BN_N: ArrayLike, v_BN_N: ArrayLike, q_BN: ArrayLike) -> None:
        self._t_ns = int(t_ns)
        self._lam = self._rate(r_BN_N, v_BN_N, q_BN)

    def update(
        self, t_ns: int, r_BN_N: ArrayLike, v_BN_N: ArrayLike, q_BN: ArrayLike
    ) -> tuple[DustImpact, ...]:
        t_ns = int(t_ns)
        if t_ns < self._t_ns:
            raise ValueError(f"time must not go backwards: at {self._t_ns} ns, asked {t_ns} ns")
        lam1 = self._rate(r_BN_N, v_BN_N, q_BN)
        lam0, self._lam = self._lam, lam1
        dt_s = (t_ns - self._t_ns) / NS_PER_S
        t0_ns, self._t_ns = self._t_ns, t_ns
        counts = self.rng.poisson(0.5 * (lam0 + lam1) * dt_s)
        if counts.sum() == 0:
            return ()
        dcm_BN = dcm_from_quat(q_BN)
        v_B = dcm_BN @ np.asarray(v_BN_N, dtype=np.float64)
        area = effective_area_m2(self.params.panels, v_B / np.linalg.norm(v_B))
        impacts: list[DustImpact] = []
        for i, n in enumerate(counts):
            if n == 0:
                continue
            grain = self.params.bins[i]
            x = _linear_rate_times(self.rng, float(lam0[i]), float(lam1[i]), int(n))
            t_imp = t0_ns + np.rint(x * (t_ns - t0_ns)).astype(np.int64)
            w = grain.mass_spread_dex
            mass = grain.mass_kg * 10.0 ** self.rng.uniform(-w / 2, w / 2, n)
            panel_idx = self.rng.choice(len(area), size=n, p=area / area.sum())
            points = np.empty((n, 3))
            for k, j in enumerate(panel_idx):
                pnl = self.params.panels[j]
                u_ax = np.asarray(pnl.axis_u_B)
                v_ax = np.cross(pnl.normal_B, u_ax)
                a, c = self.rng.uniform(-1.0, 1.0, 2)
                points[k] = (np.asarray(pnl.centre_B_m) + a * pnl.half_width_u_m * u_ax
                             + c * pnl.half_width_v_m * v_ax)
            dL = angular_impulse_N_m_s(points, v_B, mass, self.params.beta)
            for k in range(n):
                impacts.append(DustImpact(
                    int(t_imp[k]), i, float(mass[k]), tuple(float(c) for c in points[k]),
                    tuple(float(c) for c in dL[k]),
                ))
        impacts.sort(key=lambda imp: imp.t_ns)
        return tuple(impacts)


def scripted_kick(
    t_ns: int, delta_omega_B_rad_s: ArrayLike, params: SpacecraftParams
) -> AngularImpulse:
    """The angular impulse ΔL = I Δω that changes the body rate by ``delta_omega_B_rad_s``
    at ``t_ns`` (for repeatable reacquisition tests)."""
    dL = params.inertia @ np.asarray(delta_omega_B_rad_s, dtype=np.float64)
    return AngularImpulse(int(t_ns), tuple(float(c) for c in dL))
