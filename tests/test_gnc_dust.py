"""Tests of gnc.dust: coma-density impact rates, Poisson arrivals, angular impulses."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import quad

from gnc.dust import (
    DEFAULT_SHIELD,
    DustImpactGenerator,
    DustImpactParams,
    GrainBin,
    angular_impulse_N_m_s,
    expected_impacts_on_line,
    flyby_fluence,
    impact_rate_per_s,
    integrated_impacts,
    scripted_kick,
)
from gnc.dynamics import TIGHT, AttitudeDynamics, SpacecraftParams
from gnc.frames import quat_from_dcm
from gnc.trajectory import StraightLineFlyby

AREA_M2 = DEFAULT_SHIELD[0].area_m2
BINS = (
    GrainBin(3.5e8, 0.0, 0.0, 4.2e-9, 100.0),
    GrainBin(4.0e8, 0.6, 0.3, 4.2e-6, 1000.0, mass_spread_dex=0.5),
    GrainBin(6.0e8, -0.8, 0.5, 1.1e-7, 300.0),
)


def _ram_facing_dcm(fb: StraightLineFlyby) -> np.ndarray:
    """dcm_BN with −x_B along the fly-by velocity, so the shield (normal −x_B) faces the flow."""
    x = -np.asarray(fb.v_hat_N)
    y = np.asarray(fb.b_hat_N)
    return np.stack([x, y, np.cross(x, y)])


def test_line_integral_against_scipy_quad() -> None:
    """Validation Test Description: the closed-form expected count over a finite window of a
    straight-line fly-by equals scipy.integrate.quad of the model's own rate λ = A_eff ρ v
    along the trajectory, to 1e-8 relative, for bins with K1, K2 of both signs."""
    fb = StraightLineFlyby.from_sun_geometry(40.0, 750.0, 3.0, sun_B=0.4, sun_V=-0.7)
    params = DustImpactParams(BINS)
    dcm = _ram_facing_dcm(fb)

    def rate(t: float, i: int) -> float:
        r, v = fb.state(t)
        return float(impact_rate_per_s(params, r, v, dcm, fb.s_hat)[i])

    for i, grain in enumerate(BINS):
        closed = expected_impacts_on_line(grain, fb, AREA_M2, -60.0, 25.0)
        ref, _ = quad(rate, -60.0, 25.0, args=(i,), epsabs=0, epsrel=1e-12, points=[3.0],
                      limit=200)
        assert closed == pytest.approx(ref, rel=1e-8)


def test_fluence_limit_against_closed_form() -> None:
    """Validation Test Description: over t ∈ ±1e10 s the finite-window count tends to the
    whole-fly-by fluence (C/b)[π + 2K1 B + (π/2)K2(B² + V²)] (truncation 2b/(π v T) ≈ 4e-9)
    to 1e-7 relative."""
    fb = StraightLineFlyby.from_sun_geometry(15.0, 1000.0, 0.0, sun_B=-0.5, sun_V=0.6)
    for grain in BINS:
        finite = expected_impacts_on_line(grain, fb, AREA_M2, -1e10, 1e10)
        assert finite == pytest.approx(flyby_fluence(grain, fb, AREA_M2), rel=1e-7)


def test_impact_count_over_1e4_flybys_against_fluence() -> None:
    """Validation Test Description: 10⁴ seeded fly-bys (20 random geometries: 10–70 km/s,
    500–1500 km miss, random Sun direction; 500 fly-bys each). The expected count per
    fly-by is the model rate integrated along the sampled trajectory (the generator's
    per-tick trapezoid, on a sinh-spaced grid to ±10⁴ b/v); counts are Poisson from it. The
    total count per bin matches the sum of closed-form fluences within 2 % (the Poisson
    1σ here is ≤ 0.6 %)."""
    rng = np.random.default_rng(20260415)
    params = DustImpactParams(BINS)
    counts = np.zeros(len(BINS))
    expected = np.zeros(len(BINS))
    for _ in range(20):
        v = rng.uniform(10, 70)
        b = rng.uniform(500, 1500)
        s = rng.normal(size=3)
        s /= np.linalg.norm(s)
        fb = StraightLineFlyby.from_sun_geometry(v, b, 0.0, sun_B=s[0], sun_V=s[1])
        u = np.linspace(-math.asinh(1e4), math.asinh(1e4), 801)
        t = b / v * np.sinh(u)
        r, vel = fb.state(t)
        dcm = np.broadcast_to(_ram_facing_dcm(fb), (t.size, 3, 3))
        lam_total = integrated_impacts(params, t, r, vel, dcm, fb.s_hat).sum(axis=0)
        counts += rng.poisson(lam_total, size=(500, len(BINS))).sum(axis=0)
        expected += 500 * np.array([flyby_fluence(g, fb, AREA_M2) for g in BINS])
    np.testing.assert_allclose(counts, expected, rtol=0.02)
    assert expected.min() > 2.5e4  # enough counts that 2 % is more than 3 Poisson σ


def test_impact_times_against_closed_form_cdf() -> None:
    """Validation Test Description: the generator, run tick by tick (0.1 s) through a 70 km/s
    fly-by with a boosted coma, draws impact times whose distribution passes a
    Kolmogorov–Smirnov test (p > 0.001) against the CDF given by the closed-form line
    integral (itself checked against scipy quad above); its total count is within 4σ of the
    expected Poisson mean."""
    fb = StraightLineFlyby.from_sun_geometry(70.0, 1000.0, 30.0, sun_B=0.5, sun_V=0.5)
    grain = GrainBin(3.0e11, 0.7, 0.2, 1e-8, 100.0)
    params = DustImpactParams((grain,))
    q_BN = quat_from_dcm(_ram_facing_dcm(fb))
    gen = DustImpactGenerator(params, tuple(fb.s_hat_N), np.random.default_rng(7))
    t0, t1 = -20.0, 80.0
    r, v = fb.state(t0)
    gen.reset(int(t0 * 1e9), r, v, q_BN)
    times: list[float] = []
    for t_ns in range(int(t0 * 1e9) + 100_000_000, int(t1 * 1e9) + 1, 100_000_000):
        r, v = fb.state(t_ns * 1e-9)
        times.extend(imp.t_ns * 1e-9 for imp in gen.update(t_ns, r, v, q_BN))
    total = expected_impacts_on_line(grain, fb, AREA_M2, t0, t1)
    assert abs(len(times) - total) < 4 * math.sqrt(total)

    def cdf(t: np.ndarray) -> np.ndarray:
        return np.array([expected_impacts_on_line(grain, fb, AREA_M2, t0, x) for x in t]) / total

    assert stats.kstest(np.array(times), cdf).pvalue > 1e-3


def test_impulse_of_1mm_grain_against_design_value() -> None:
    """Validation Test Description: a 1 mm-radius grain (1000 kg/m³) at 70 km/s carries
    m v ≈ 0.29 N s (DESIGN.md §7: ~0.3 N s); hitting 1 m off the centre of mass
    perpendicular to the flow it gives |ΔL| = β m v · 1 m, with the sign of r × (−v)."""
    m = 4 / 3 * math.pi * (1e-3) ** 3 * 1000.0
    dL = angular_impulse_N_m_s(np.array([0.0, 1.0, 0.0]), np.array([70.0, 0, 0]), m, 2.0)
    assert m * 7e4 == pytest.approx(0.293, abs=0.001)
    np.testing.assert_allclose(dL, [0.0, 0.0, 2.0 * m * 7e4], rtol=1e-12)


def test_generated_impulses_against_cross_product() -> None:
    """Validation Test Description: every impact the generator draws lies on the shield
    panel (in its plane to 1e-12 m, inside its half-widths), has a mass inside the bin's
    log-uniform range, and carries ΔL = r × (−β m v_BN_B) to 1e-12 relative."""
    fb = StraightLineFlyby(70.0, 1000.0)
    grain = GrainBin(1.0e12, 0.0, 0.0, 1e-6, 600.0, mass_spread_dex=1.0)
    params = DustImpactParams((grain,), beta=3.0)
    q_BN = quat_from_dcm(_ram_facing_dcm(fb))
    gen = DustImpactGenerator(params, tuple(fb.s_hat_N), np.random.default_rng(3))
    r, v = fb.state(-1.0)
    gen.reset(-1_000_000_000, r, v, q_BN)
    r, v = fb.state(0.0)
    impacts = gen.update(0, r, v, q_BN)
    assert len(impacts) > 100
    panel = DEFAULT_SHIELD[0]
    v_B = _ram_facing_dcm(fb) @ v
    for imp in impacts:
        p = np.asarray(imp.point_B_m) - panel.centre_B_m
        assert abs(p @ panel.normal_B) < 1e-12
        assert abs(p @ panel.axis_u_B) <= panel.half_width_u_m
        assert 10**-0.5 * 1e-6 <= imp.mass_kg <= 10**0.5 * 1e-6
        ref = np.cross(imp.point_B_m, -3.0 * imp.mass_kg * v_B * 1e3)
        np.testing.assert_allclose(imp.dL_B_N_m_s, ref, rtol=1e-12)
        assert -1_000_000_000 < imp.t_ns <= 0


def test_shield_edge_on_sees_no_impacts() -> None:
    """Validation Test Description: with the shield normal perpendicular to the flow the
    effective area A max(0, n̂·v̂) is zero, so the rate is exactly 0."""
    fb = StraightLineFlyby(70.0, 1000.0)
    params = DustImpactParams(BINS)
    dcm = np.stack([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
    r, v = fb.state(0.0)
    assert np.all(impact_rate_per_s(params, r, v, dcm, fb.s_hat) == 0.0)


def test_scripted_kick_against_rate_change() -> None:
    """Validation Test Description: a scripted kick built for Δω = (0, 1, 0)°/s and applied
    by the dynamics changes the body rate by exactly that (1e-12 rad/s) at the kick time."""
    params = SpacecraftParams()
    dyn = AttitudeDynamics(params, TIGHT)
    dyn.reset(0)
    kick = scripted_kick(500_000_000, np.radians([0.0, 1.0, 0.0]), params)
    st = dyn.update(500_000_000, impulses=[kick])
    np.testing.assert_allclose(st.omega_BN_B, np.radians([0.0, 1.0, 0.0]), atol=1e-12)
