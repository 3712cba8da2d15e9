"""Closed-loop pointing tests on the kinematic (no-renderer) loop."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gnc.control import Mode, tracking_authority_required
from gnc.dust import DustImpactParams, GrainBin, scripted_kick
from gnc.dynamics import SpacecraftParams
from gnc.kinematic_loop import LoopConfig, run_kinematic_loop
from gnc.trajectory import StraightLineFlyby

DEG = math.pi / 180
# Tracking a 70 km/s, 1000 km fly-by with a body-fixed camera needs 1.4 N m and 31 N m s
# about the 450 kg m² axis (tracking_authority_required): CMG-class authority, not the
# default 0.2 N m / 15 N m s wheels. The agile preset is what the loop needs to track.
AGILE = SpacecraftParams(wheel_torque_limit_N_m=2.0, wheel_momentum_limit_N_m_s=40.0)


@pytest.mark.parametrize("controller", ["pd", "mpc"])
def test_boresight_error_through_ca_at_70_km_s(controller: str) -> None:
    """Validation Test Description: with perfect measurements and navigation, the closed
    loop (10 Hz control, RK4 truth dynamics) keeps the camera boresight within 0.1° of the
    true nucleus direction from −60 s to +60 s around closest approach of a 70 km/s,
    1000 km fly-by (LOS rate 4.01°/s at CA), and the wheel momentum inside its 40 N m s
    limit."""
    rec = run_kinematic_loop(LoopConfig(StraightLineFlyby(70.0, 1000.0), -60.0, 60.0,
                                        params=AGILE, controller=controller))
    assert rec.boresight_error_rad.max() <= 0.1 * DEG
    assert np.abs(rec.h_B).max() <= 40.0 + 1e-9


def test_default_wheels_track_15_km_s_but_not_70_km_s() -> None:
    """Validation Test Description: the default wheels (0.2 N m, 15 N m s) keep the
    boresight within 0.1° through a 15 km/s fly-by (needs 0.06 N m, 6.8 N m s by the closed
    form θ̈_max = (3√3/8)(v/b)²), while at 70 km/s the closed form asks for more than the
    limits, and the loop, respecting them (|h| ≤ 15 N m s), loses the nucleus (error > 1°)."""
    default = SpacecraftParams()
    tau, h = tracking_authority_required(15.0, 1000.0, 450.0)
    assert tau < 0.2 and h < 15.0
    rec = run_kinematic_loop(LoopConfig(StraightLineFlyby(15.0, 1000.0), -150.0, 150.0,
                                        params=default))
    assert rec.boresight_error_rad.max() <= 0.1 * DEG
    tau, h = tracking_authority_required(70.0, 1000.0, 450.0)
    assert tau > 0.2 and h > 15.0
    rec = run_kinematic_loop(LoopConfig(StraightLineFlyby(70.0, 1000.0), -30.0, 30.0,
                                        params=default))
    assert np.abs(rec.h_B).max() <= 15.0 + 1e-9
    assert rec.boresight_error_rad.max() > 1.0 * DEG


def test_reacquisition_after_1_deg_s_kick() -> None:
    """Validation Test Description: with the navigation filter in the loop (0.1 mrad LOS
    noise, 100 ms latency) and the default wheels, a scripted 1°/s kick about x_B at
    t = −200 s (15 km/s fly-by) throws the nucleus out of the 5° field: the mode logic goes
    TRACK → SEARCH → REACQUIRE → TRACK and is back in TRACK within 110 s of the kick (the
    torque-limited bound: stopping 8.7 N m s at 0.2 N m takes 44 s and 22°, and the slew
    back runs on the braking curve); 30 s later the boresight error is < 0.05°."""
    params = SpacecraftParams()
    kick = scripted_kick(-200_000_000_000, np.array([1.0, 0.0, 0.0]) * DEG, params)
    rec = run_kinematic_loop(LoopConfig(
        StraightLineFlyby(15.0, 1000.0), -210.0, -60.0, params=params, kicks=(kick,),
        perfect_navigation=False, los_sigma_rad=1e-4, latency_ns=100_000_000, seed=4))
    modes = np.array([m.value for m in rec.mode])
    after = rec.t_s > -200.0
    assert "search" in modes[after] and "reacquire" in modes[after]
    i_search = int(np.argmax(after & (modes == "search")))
    first_track = rec.t_s[i_search + int(np.argmax(modes[i_search:] == "track"))]
    assert first_track - (-200.0) <= 110.0
    settled = rec.t_s > first_track + 30.0
    assert np.all(modes[settled] == "track")
    assert rec.boresight_error_rad[settled].max() < 0.05 * DEG
    assert rec.nav_min_eig.min() > 0 and rec.nav_asymmetry.max() <= 1e-12


@pytest.mark.parametrize("kick_deg_s", [2.0, 5.0])
def test_kicks_near_ca_stay_numerically_stable(kick_deg_s: float) -> None:
    """Validation Test Description: a kick of 2°/s or 5°/s (about (1,1,1)/√3) 5 s before
    closest approach of a 70 km/s fly-by, with the filter in the loop: every recorded state
    is finite, the wheels stay inside ±40 N m s, lock loss is detected (SEARCH), and the
    filter covariance is symmetric to 1e-12 with a positive minimum eigenvalue at every
    step."""
    kick = scripted_kick(-5_000_000_000, kick_deg_s * DEG / math.sqrt(3) * np.ones(3), AGILE)
    rec = run_kinematic_loop(LoopConfig(
        StraightLineFlyby(70.0, 1000.0), -30.0, 30.0, params=AGILE, kicks=(kick,),
        perfect_navigation=False, los_sigma_rad=1e-4, latency_ns=100_000_000, seed=2))
    assert np.all(np.isfinite(rec.omega_BN_B)) and np.all(np.isfinite(rec.boresight_error_rad))
    assert np.abs(rec.h_B).max() <= 40.0 + 1e-9
    assert Mode.SEARCH in rec.mode
    assert rec.nav_min_eig.min() > 0 and rec.nav_asymmetry.max() <= 1e-12


def test_dust_impulses_close_the_momentum_budget() -> None:
    """Validation Test Description: with dust impacts on (a boosted 300 µm bin, β = 2) and a
    scripted kick, wheel torques are internal, so the system's inertial angular momentum
    dcm_NB(Iω + h) changes by exactly the sum of the applied impulses dcm_NB(t_i) ΔL_i
    (1e-9 N m s, the RK4 truth integrator's conservation error over 20 s being far below)."""
    grain = GrainBin(C_km_inv=3e10, K1=0.5, K2=0.2, mass_kg=1.1e-7, radius_um=300.0)
    kick = scripted_kick(-3_000_000_000, np.array([0.0, 0.2, 0.0]) * DEG, AGILE)
    rec = run_kinematic_loop(LoopConfig(
        StraightLineFlyby.from_sun_geometry(70.0, 1000.0, 0.0, 0.3, -0.4), -10.0, 10.0,
        params=AGILE, kicks=(kick,), dust=DustImpactParams((grain,), beta=2.0), seed=8))
    assert len(rec.impacts) > 50
    assert np.linalg.norm(rec.impulse_sum_N) > 1e-3
    np.testing.assert_allclose(rec.momentum_change_N, rec.impulse_sum_N, atol=1e-9)
