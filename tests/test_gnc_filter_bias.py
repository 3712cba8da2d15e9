"""Tests of the fused filter's Gauss–Markov states (CoB bias per camera, common attitude
error) against a float64 textbook reference filter and χ² NEES bounds."""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2

from gnc.filter import (
    FusedNavFilter,
    LosMeasurement,
    cv_process_noise,
    cv_transition,
    ekf_update_los_aug,
    gm_transition,
    nees,
)
from gnc.frames import tangent_basis

Q = 1e-12  # [km² s⁻³]
NS = 1_000_000_000


def test_gauss_markov_transition_against_brown_hwang() -> None:
    """Validation Test Description: with a constant steady-state covariance the transition is
    the first-order Gauss–Markov process of Brown & Hwang (2012, eq. 4.2.13): A = e^{−Δt/τ} I,
    Q = σ²(1 − e^{−2Δt/τ}) I, to 1e-15; with a changing one, a prior of covariance S_old
    becomes S_new exactly (A S_old Aᵀ + Q = S_new, to 1e-12 relative)."""
    S = 4e-8 * np.eye(3)
    A, Qd = gm_transition(S, S, 20.0, 0.5)
    phi = math.exp(-0.5 / 20.0)
    np.testing.assert_allclose(A, phi * np.eye(3), atol=1e-15)
    np.testing.assert_allclose(Qd, 4e-8 * (1 - phi**2) * np.eye(3), atol=1e-21)
    rng = np.random.default_rng(0)
    M1, M2 = rng.normal(size=(3, 3)), rng.normal(size=(3, 3))
    S_old, S_new = 1e-8 * (M1 @ M1.T + np.eye(3)), 1e-8 * (M2 @ M2.T + np.eye(3))
    A, Qd = gm_transition(S_old, S_new, 3.0, 1.0)
    np.testing.assert_allclose(A @ S_old @ A.T + Qd, S_new, rtol=1e-12)


def _reference_step(x, P, dt, sig_b, tau, u_meas, sigma):  # noqa: ANN001, ANN202
    """A plain textbook EKF, written out step by step (Bar-Shalom et al. 2001 §5.2;
    Crassidis & Junkins 2012 §5.3), on [r, v, b] with h = E(−r/|r| + b), H = [−E/|r|, 0, E]
    (∂û/∂r = −(I − ûûᵀ)/|r| and E ⊥ û), a Gauss–Markov b with φ = e^{−Δt/τ}, and the
    covariance update in Joseph form."""
    F = np.eye(9)
    F[0:6, 0:6] = cv_transition(dt)
    phi = math.exp(-dt / tau)
    F[6:9, 6:9] = phi * np.eye(3)
    Qd = np.zeros((9, 9))
    Qd[0:6, 0:6] = cv_process_noise(dt, Q)
    Qd[6:9, 6:9] = sig_b**2 * (1 - phi**2) * np.eye(3)
    x = F @ x
    P = F @ P @ F.T + Qd
    u = u_meas / np.linalg.norm(u_meas)
    E = tangent_basis(u)
    r = x[0:3]
    h = E @ (-r / np.linalg.norm(r) + x[6:9])
    H = np.zeros((2, 9))
    uh = -r / np.linalg.norm(r)
    H[:, 0:3] = -E @ (np.eye(3) - np.outer(uh, uh)) / np.linalg.norm(r)
    H[:, 6:9] = E
    R = sigma**2 * np.eye(2)
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    x = x + K @ (0.0 - h)
    IKH = np.eye(9) - K @ H
    P = IKH @ P @ IKH.T + K @ R @ K.T
    return x, 0.5 * (P + P.T)


def test_bias_state_update_against_reference_filter() -> None:
    """Validation Test Description: 200 steps (0.5 s) of a 70 km/s fly-by through closest
    approach with a camera whose LOS carries a Gauss–Markov bias (σ 300 µrad, τ 20 s): the
    augmented update (one iteration: the plain EKF) and the Gauss–Markov prediction give the
    same state and covariance as the textbook reference filter written out in this test, to
    1e-9 relative in the covariance and 1e-9 km / 1e-12 rad in the state."""
    rng = np.random.default_rng(2)
    sig_b, tau, sigma, dt = 3e-4, 20.0, 5e-5, 0.5
    P0 = np.diag([20.0**2] * 3 + [0.005**2] * 3 + [sig_b**2] * 3)
    x_ref = np.array([-3500.0, 1000.0, 0.0, 70.0, 0.0, 0.0, 0, 0, 0])
    P_ref = P0.copy()
    x, P = x_ref.copy(), P0.copy()
    S = sig_b**2 * np.eye(3)
    for k in range(200):
        t = -50.0 + k * dt
        r_true = np.array([70.0 * t, 1000.0, 0.0])
        u = -r_true / np.linalg.norm(r_true) + 1e-4 * rng.normal(size=3)
        x_ref, P_ref = _reference_step(x_ref, P_ref, dt, sig_b, tau, u, sigma)
        F = np.eye(9)
        Qd = np.zeros((9, 9))
        F[0:6, 0:6] = cv_transition(dt)
        Qd[0:6, 0:6] = cv_process_noise(dt, Q)
        A, Qb = gm_transition(S, S, tau, dt)
        F[6:9, 6:9], Qd[6:9, 6:9] = A, Qb
        x, P = F @ x, F @ P @ F.T + Qd
        x, P, _ = ekf_update_los_aug(x, P, [u], [sigma], [6], iterations=1)
    np.testing.assert_allclose(P, P_ref, rtol=1e-9, atol=1e-9 * np.abs(P_ref).max() * 1e-6)
    np.testing.assert_allclose(x[0:6], x_ref[0:6], atol=1e-9)
    np.testing.assert_allclose(x[6:9], x_ref[6:9], atol=1e-12)


def _fused_monte_carlo(with_bias_states: bool, n: int, seed: int) -> np.ndarray:
    """n fly-bys (70 km/s, 1000 km, CA − 30 s … CA + 15 s, 5 Hz) whose LOS carries a true
    Gauss–Markov bias (σ 300 µrad per axis, τ 15 s) and white noise of 50 µrad, through
    FusedNavFilter; returns the NEES of [r, v] per (step, run)."""
    rng = np.random.default_rng(seed)
    sig_b, tau, sigma, dt = 3e-4, 15.0, 5e-5, 0.2
    P0 = np.diag([5.0**2] * 3 + [0.005**2] * 3)
    steps = int(45.0 / dt)
    out = np.zeros((steps, n))
    phi = math.exp(-dt / tau)
    for run in range(n):
        x_true = np.array([-2100.0, 1000.0, 0.0, 70.0, 0.0, 0.0])
        f = FusedNavFilter(horizon_ns=0, q_km2_s3=Q)
        t0 = -30 * NS
        x0 = x_true + rng.multivariate_normal(np.zeros(6), P0)
        f.reset(t0, x0[:3], x0[3:], P0)
        b = sig_b * rng.normal(size=3)
        Qd = cv_process_noise(dt, Q)
        for k in range(1, steps + 1):
            t_ns = t0 + round(k * dt * NS)
            x_true = cv_transition(dt) @ x_true + rng.multivariate_normal(np.zeros(6), Qd)
            b = phi * b + sig_b * math.sqrt(1 - phi**2) * rng.normal(size=3)
            u = -x_true[:3] / np.linalg.norm(x_true[:3])
            E = tangent_basis(u)
            um = u + E.T @ E @ b + sigma * rng.normal(size=2) @ E
            if with_bias_states:
                m = LosMeasurement(t_ns, tuple(um), sigma, source="cam", bias_sigma_rad=sig_b,
                                   bias_tau_s=tau)
            else:  # the earlier treatment: the bias folded into a white σ
                m = LosMeasurement(t_ns, tuple(um), float(np.hypot(sigma, sig_b)), source="cam")
            est = f.update(t_ns, [m])
            out[k - 1, run] = nees(est.x, est.cov, x_true)
    return out


def test_fused_nees_with_bias_states_against_chi_square_bounds() -> None:
    """Validation Test Description: 20 seeded fly-bys whose LOS has a persistent bias (σ 300
    µrad, τ 15 s, 6× the white noise): with the bias as a Gauss–Markov state the run-averaged
    NEES of [r, v] lies inside its 95 % χ²(120)/20 bounds at ≥ 90 % of the steps after the
    first 5 s; with the bias folded into a white σ (the filter before), the NEES near CA
    (±10 s) averages above the upper bound (the filter is optimistic: the bias does not
    average out, σ does)."""
    lo, hi = chi2.ppf([0.025, 0.975], 120) / 20
    q = _fused_monte_carlo(True, 20, seed=7)
    m = q[25:].mean(axis=1)
    assert np.mean((m > lo) & (m < hi)) >= 0.9
    q_white = _fused_monte_carlo(False, 20, seed=7)
    t = -30.0 + 0.2 * np.arange(1, q.shape[0] + 1)
    near = np.abs(t) <= 10.0
    assert q_white[near].mean() > hi


def test_common_attitude_state_counts_the_shared_error_once() -> None:
    """Validation Test Description: two co-aligned cameras (σ 20 µrad each) referred to the
    same attitude whose error (σ 200 µrad per axis) persists for 1 s (τ = 1 s): after 50
    simultaneous pairs at 10 Hz the LOS σ the filter reports (NavEstimate.los_sigma_rad) is
    no smaller than what the attitude error alone allows over a 5 s window, 200 µrad/√5 × 0.8,
    whereas treating the attitude error as white per instant gives ≤ 200 µrad/√50 × 1.2."""
    t0 = 0
    P0 = np.diag([50.0**2] * 3 + [0.01**2] * 3)
    r0 = np.array([-1e4, 1000.0, 0.0])
    v0 = np.array([70.0, 0.0, 0.0])
    sig_c = 2e-4
    cov = tuple((sig_c**2 * np.eye(3)).ravel())
    sig = {}
    for tau in (1.0, 0.0):
        f = FusedNavFilter(horizon_ns=0, q_km2_s3=Q)
        f.reset(t0, r0, v0, P0)
        est = None
        for k in range(1, 51):
            t = k * 0.1
            r = r0 + v0 * t
            u = tuple(-r / np.linalg.norm(r))
            ms = [LosMeasurement(round(t * NS), u, 2e-5, source=s, common_cov_N=cov,
                                 common_tau_s=tau) for s in ("a", "b")]
            est = f.update(round(t * NS), ms)
        assert est is not None
        sig[tau] = est.los_sigma_rad
    assert sig[1.0] >= 0.8 * sig_c / math.sqrt(5)
    assert sig[0.0] <= 1.2 * sig_c / math.sqrt(50)
