"""Tests of gnc.control: PD error dynamics, MPC, authority bound and mode logic."""

from __future__ import annotations

import math

import numpy as np
import pytest

from gnc.control import (
    Mode,
    MPCController,
    PDController,
    PointingModeManager,
    tracking_authority_required,
    tracking_error,
)
from gnc.dynamics import TIGHT, AttitudeDynamics, AttitudeState, SpacecraftParams
from gnc.guidance import AttitudeReference

BIG = SpacecraftParams(wheel_torque_limit_N_m=100.0, wheel_momentum_limit_N_m_s=1000.0)
REF0 = AttitudeReference(0, (0.0, 0.0, 0.0, 1.0), (0.0, 0.0, 0.0), (0.0, 0.0, 0.0))


def test_pd_error_against_damped_oscillator() -> None:
    """Validation Test Description: with limits far away and a static reference, a 0.005 rad
    single-axis error under the PD (ωn = 0.6 rad/s, ζ = 0.9, 1 ms control on TIGHT
    dynamics) follows the closed form of φ̈ + 2ζωn φ̇ + ωn² φ = 0,
    φ(t) = e^(−ζωn t)(φ0 cos ωd t + ζωn φ0/ωd sin ωd t), to 2e-6 rad over 8 s."""
    pd = PDController(BIG)
    dyn = AttitudeDynamics(BIG, TIGHT)
    phi0 = 0.005
    # dcm_BN = I − [φ×] for B rotated by +φ from N: scipy's rotation vector is −φ
    q0 = (math.sin(-phi0 / 2), 0.0, 0.0, math.cos(phi0 / 2))
    state = dyn.reset(0, q0)
    wn, z = pd.omega_n_rad_s, pd.zeta
    wd = wn * math.sqrt(1 - z * z)
    worst = 0.0
    for k in range(8000):
        cmd = pd.update(k * 1_000_000, state, REF0, 1e-3)
        state = dyn.update((k + 1) * 1_000_000, cmd)
        t = (k + 1) * 1e-3
        ref = math.exp(-z * wn * t) * (phi0 * math.cos(wd * t)
                                       + z * wn * phi0 / wd * math.sin(wd * t))
        phi = tracking_error(state, REF0)[0][0]
        worst = max(worst, abs(phi - ref))
    assert worst < 2e-6


def _riccati_first_gain(A: np.ndarray, B: np.ndarray, Q: np.ndarray, r: float,
                        N: int) -> np.ndarray:
    """Finite-horizon discrete LQR by the backward Riccati recursion (terminal weight Q)."""
    P = Q.copy()
    K = np.zeros((1, 2))
    for _ in range(N):
        K = np.linalg.solve(r + B.T @ P @ B, B.T @ P @ A)
        P = Q + A.T @ P @ (A - B @ K)
    return K


def test_mpc_unconstrained_move_against_riccati_lqr() -> None:
    """Validation Test Description: for a small error (no constraint active) the MPC's first
    move on each axis equals the finite-horizon LQR gain from the backward Riccati recursion
    (an independent algorithm for the same cost) applied to (φ, ω), to 1e-6 relative."""
    mpc = MPCController(BIG, dt_s=0.1, horizon=20)
    phi = np.array([1e-4, -2e-4, 5e-5])
    w = np.array([1e-5, 2e-5, -1e-5])
    u = mpc.feedback_torque(phi, w, np.zeros(3), np.zeros(3))
    dt = 0.1
    for a, inertia in enumerate(np.diag(BIG.inertia)):
        A = np.array([[1.0, dt], [0.0, 1.0]])
        B = np.array([[0.5 * dt * dt], [dt]]) / inertia
        Q = np.diag([mpc.q_angle, mpc.q_rate])
        K = _riccati_first_gain(A, B, Q, mpc.r_torque, 20)
        assert u[a] == pytest.approx((-K @ np.array([phi[a], w[a]])).item(), rel=1e-6)


def test_mpc_respects_torque_and_momentum_limits() -> None:
    """Validation Test Description: for a large error the MPC's total torque stays within
    ±0.2 N m (1e-9) and the momentum it plans stays within ±15 N m s: with a wheel at
    14.99 N m s and an error that asks to spin it up further, the first move cannot
    push h past the limit within one step."""
    params = SpacecraftParams()
    mpc = MPCController(params)
    u = mpc.feedback_torque(np.array([0.3, -0.3, 0.2]), np.zeros(3), np.zeros(3), np.zeros(3))
    assert np.all(np.abs(u) <= 0.2 + 1e-9)
    h0 = np.array([-14.99, 0.0, 0.0])
    u = mpc.feedback_torque(np.array([-0.3, 0.0, 0.0]), np.zeros(3), np.zeros(3), h0)
    assert h0[0] - 0.1 * u[0] >= -15.0 - 1e-9


def test_authority_bound_against_numerical_derivative() -> None:
    """Validation Test Description: the closed-form peak torque and momentum to follow
    θ(t) = atan(v t/b) equal I·max|θ̈| and I·max|θ̇| from finite differences on a 1 ms grid
    to 1e-5 relative (70 km/s, 1000 km, 450 kg m²: 1.45 N m and 31.5 N m s)."""
    t = np.arange(-60.0, 60.0, 1e-3)
    theta = np.arctan(70.0 * t / 1000.0)
    rate = np.gradient(theta, t)
    acc = np.gradient(rate, t)
    tau, h = tracking_authority_required(70.0, 1000.0, 450.0)
    assert tau == pytest.approx(450.0 * np.abs(acc).max(), rel=1e-5)
    assert h == pytest.approx(450.0 * np.abs(rate).max(), rel=1e-5)


def test_mode_manager_sequence() -> None:
    """Validation Test Description: the mode logic goes TRACK → SEARCH after 0.3 s without a
    valid LOS, draws an Archimedean spiral (radius a θ with a = pitch/2π, checked to 1e-12)
    only while settled, → REACQUIRE at the first valid LOS, back to SEARCH on a miss, and →
    TRACK after 3 valid LOS in a row with the offset back to zero."""
    mm = PointingModeManager()
    mm.reset(0)
    tick = 100_000_000
    assert mm.update(tick, True).mode is Mode.TRACK
    st = None
    for k in range(2, 6):
        st = mm.update(k * tick, None)
    assert st is not None and st.mode is Mode.SEARCH
    offsets = []
    for k in range(6, 60):
        st = mm.update(k * tick, False)
        offsets.append(st.offset_C_rad)
    a = mm.scan_pitch_rad / (2 * math.pi)
    theta = mm._spiral_angle
    assert math.hypot(*offsets[-1]) == pytest.approx(a * theta, abs=1e-12)
    frozen = mm.update(60 * tick, False, attitude_error_rad=math.radians(2.0)).offset_C_rad
    assert frozen == pytest.approx(offsets[-1], abs=1e-15)
    assert mm.update(61 * tick, True).mode is Mode.REACQUIRE
    assert mm.update(62 * tick, False).mode is Mode.SEARCH
    assert mm.update(63 * tick, True).mode is Mode.REACQUIRE
    mm.update(64 * tick, True)
    st = mm.update(65 * tick, True)
    assert st.mode is Mode.TRACK and st.offset_C_rad == (0.0, 0.0)


def test_pd_saturates_per_wheel_limits() -> None:
    """Validation Test Description: for a 30° error the PD's wheel command is clipped to
    ±0.2 N m per axis (exactly), and a wheel at +15 N m s gets no command that spins it up."""
    pd = PDController(SpacecraftParams())
    q = (math.sin(math.radians(15)), 0.0, 0.0, math.cos(math.radians(15)))
    st = AttitudeState(0, q, (0.0, 0.0, 0.0), (15.0, 0.0, 0.0))
    u = np.array(pd.update(0, st, REF0, 0.1).u_B_N_m)
    assert np.all(np.abs(u) <= 0.2)
    assert u[0] <= 0.0
