"""Tests of gnc.attitude (the MEKF) and gnc.sensors.quest_covariance."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation
from scipy.stats import chi2

from gnc.attitude import AttitudeMekf, mekf_discretise
from gnc.filter import AttitudeMeasurement
from gnc.sensors import Gyro, GyroParams, quest_covariance

ARCSEC = math.pi / 180 / 3600


def _skew(w: np.ndarray) -> np.ndarray:
    return np.array([[0, -w[2], w[1]], [w[2], 0, -w[0]], [-w[1], w[0], 0]])


def test_transition_against_closed_form() -> None:
    """Validation Test Description: for a constant bias (τ = ∞) Φ equals the closed form
    (Markley & Crassidis 2014, eq. 6.83, in this module's sign of ε): Φ11 = exp(−[ω×]Δt)
    (Rodrigues), Φ12 = ∫₀^Δt exp(−[ω×]s) ds = IΔt − (1 − cos θ)/|ω|² [ω×] +
    (θ − sin θ)/|ω|³ [ω×]², θ = |ω|Δt, Φ22 = I; to 1e-12 at 0.3 rad/s over 0.5 s."""
    w = np.array([0.1, -0.25, 0.12])
    dt = 0.5
    Phi, _ = mekf_discretise(w, dt, GyroParams(1e-6, 0.0, math.inf))
    n = np.linalg.norm(w)
    th = n * dt
    W = _skew(w)
    phi11 = np.eye(3) - math.sin(th) / n * W + (1 - math.cos(th)) / n**2 * W @ W
    phi12 = np.eye(3) * dt - (1 - math.cos(th)) / n**2 * W + (th - math.sin(th)) / n**3 * W @ W
    np.testing.assert_allclose(Phi[0:3, 0:3], phi11, atol=1e-12)
    np.testing.assert_allclose(Phi[0:3, 3:6], phi12, atol=1e-12)
    np.testing.assert_allclose(Phi[3:6, 3:6], np.eye(3), atol=1e-12)
    np.testing.assert_allclose(Phi[3:6, 0:3], 0.0, atol=1e-15)


def test_process_noise_against_textbook() -> None:
    """Validation Test Description: at zero rate, with a bias random walk of density σ_u²
    (a Gauss–Markov bias with τ = 10⁹ s and σ_b² = σ_u² τ / 2), Q_d equals Markley &
    Crassidis 2014, eq. 6.93: Q11 = σ_v²Δt + σ_u²Δt³/3, Q12 = σ_u²Δt²/2, Q22 = σ_u²Δt,
    to 1e-6 relative."""
    sv, su, dt, tau = 2e-6, 3e-8, 0.7, 1e9
    _, Q = mekf_discretise(np.zeros(3), dt, GyroParams(sv, su * math.sqrt(tau / 2), tau))
    i3 = np.eye(3)
    np.testing.assert_allclose(Q[0:3, 0:3], (sv**2 * dt + su**2 * dt**3 / 3) * i3, rtol=1e-6,
                               atol=1e-30)
    np.testing.assert_allclose(Q[0:3, 3:6], su**2 * dt**2 / 2 * i3, rtol=1e-6, atol=1e-30)
    np.testing.assert_allclose(Q[3:6, 3:6], su**2 * dt * i3, rtol=1e-6, atol=1e-30)


def _random_stars(rng: np.random.Generator, n: int, half_fov_rad: float) -> np.ndarray:
    xy = rng.uniform(-math.tan(half_fov_rad), math.tan(half_fov_rad), (n, 2))
    b = np.column_stack([xy, np.ones(n)])
    return b / np.linalg.norm(b, axis=1, keepdims=True)


def test_quest_covariance_against_monte_carlo_wahba() -> None:
    """Validation Test Description: 12 stars in a 10° field with 30″ of noise per tangent
    axis; 4000 SVD (Wahba) solutions by scipy's ``align_vectors``; the sample covariance of
    the attitude errors equals the QUEST covariance σ²(Σ(I − bbᵀ))⁻¹ (Shuster & Oh 1981) to
    10 % per axis variance (4000 samples: ±4.5 % at 2σ), and roll about the boresight is the
    worst axis."""
    rng = np.random.default_rng(4)
    b = _random_stars(rng, 12, math.radians(5))
    sigma = 30 * ARCSEC
    P = quest_covariance(b, sigma)
    errs = []
    for _ in range(4000):
        noisy = []
        for v in b:
            helper = np.array([1.0, 0, 0]) if abs(v[0]) < 0.9 else np.array([0, 1.0, 0])
            e1 = np.cross(v, helper)
            e1 /= np.linalg.norm(e1)
            e2 = np.cross(v, e1)
            d = v + sigma * (rng.normal() * e1 + rng.normal() * e2)
            noisy.append(d / np.linalg.norm(d))
        # solve the measured frame from the catalogue: rotation taking b to the noisy vectors
        rot, _ = Rotation.align_vectors(np.array(noisy), b)
        errs.append(rot.as_rotvec())
    C = np.cov(np.array(errs).T)
    np.testing.assert_allclose(np.diag(C), np.diag(P), rtol=0.10)
    assert np.argmax(np.diag(P)) == 2


def _simulate(
    n_runs: int, gyro: GyroParams, duration_s: float, seed: int, latency_steps: int = 0,
) -> tuple[np.ndarray, list[AttitudeMekf]]:
    """Truth (a slewing body), the gnc.sensors gyro, and a 4 Hz tracker whose noise has an
    anisotropic QUEST covariance; returns the NEES of [ε, Δβ] per (step, run)."""
    rng = np.random.default_rng(seed)
    dt_ns = 50_000_000
    dt = dt_ns / 1e9
    steps = int(duration_s / dt)
    b = _random_stars(np.random.default_rng(1), 8, math.radians(7))
    R_B = quest_covariance(b, 0.2 * math.radians(20) / 512)
    L = np.linalg.cholesky(R_B)
    out = np.zeros((steps, n_runs))
    filters = []
    for run in range(n_runs):
        dcm = Rotation.random(random_state=run + seed).as_matrix()
        g = Gyro(gyro, np.random.default_rng(rng.integers(1 << 31)))
        g.reset(0)
        f = AttitudeMekf(gyro)
        sig0 = 1e-3
        eps0 = sig0 * rng.normal(size=3)
        f.reset(0, Rotation.from_matrix(Rotation.from_rotvec(-eps0).as_matrix() @ dcm).as_quat(),
                sig0)
        queue: list[AttitudeMeasurement] = []
        for k in range(1, steps + 1):
            t = k * dt
            w = np.array([0.02 * math.sin(0.3 * t), 0.05, -0.01 * math.cos(0.2 * t)])
            w_prev = np.array([0.02 * math.sin(0.3 * (t - dt)), 0.05,
                               -0.01 * math.cos(0.2 * (t - dt))])
            w_mean = 0.5 * (w + w_prev)
            dcm = Rotation.from_rotvec(-dt * w_mean).as_matrix() @ dcm
            meas = g.update(k * dt_ns, w_mean)
            f.propagate(k * dt_ns, meas.omega_B_rad_s)
            if k % 5 == 0:
                nu = L @ rng.normal(size=3)
                q = Rotation.from_matrix(Rotation.from_rotvec(nu).as_matrix() @ dcm).as_quat()
                queue.append(AttitudeMeasurement(k * dt_ns, tuple(q), 0.0, "st",
                                                 tuple(R_B.ravel())))
            ready = [m for m in queue if m.t_ns <= (k - latency_steps) * dt_ns]
            queue = [m for m in queue if m not in ready]
            f.update(k * dt_ns, ready)
            est = Rotation.from_quat(f.q_BN_at(None)).as_matrix()
            e = np.concatenate([Rotation.from_matrix(dcm @ est.T).as_rotvec(),
                                g.bias_B_rad_s - f.bias_B_rad_s])
            out[k - 1, run] = e @ np.linalg.solve(f.P, e)
        filters.append(f)
    return out, filters


@pytest.mark.parametrize("latency_steps", [0, 2])
def test_mekf_nees_against_chi_square_bounds(latency_steps: int) -> None:
    """Validation Test Description: 16 seeded runs of 30 s of a slewing body (≈ 3°/s), the
    gnc.sensors gyro (ARW 1.5e-6 rad/√s, a Gauss–Markov bias of 1e-5 rad/s = 2°/h, τ 10⁴ s)
    and a 4 Hz star tracker with an anisotropic QUEST covariance (8 stars, roll 5× the
    cross-boresight σ), delivered at once or 0.1 s late: the run-averaged NEES of
    [ε, Δβ] lies inside its 95 % χ²(96)/16 bounds at ≥ 75 % of the steps after the first
    second (not 90 %: the gyro-bias error decorrelates only over ~10 s, so the 580 steps hold
    ~30 independent values of the run average, whose excursions cover tens of steps at a
    time), and the all-step mean inside them too."""
    gyro = GyroParams(1.5e-6, 1e-5, 1e4)
    q, _ = _simulate(16, gyro, 30.0, seed=3, latency_steps=latency_steps)
    lo, hi = chi2.ppf([0.025, 0.975], 96) / 16
    m = q[20:].mean(axis=1)
    assert np.mean((m > lo) & (m < hi)) >= 0.75
    assert lo < m.mean() < hi


def test_gyro_bias_estimated_within_its_sigma() -> None:
    """Validation Test Description: with a 2°/h gyro bias (prior 1σ 1e-5 rad/s per axis),
    30 s of 4 Hz tracker updates on a slewing body shrink the bias σ below 30 % of the prior
    on every axis of every run."""
    gyro = GyroParams(1.5e-6, 1e-5, 1e4)
    _, filters = _simulate(3, gyro, 30.0, seed=9)
    for f in filters:
        sig = np.sqrt(np.diag(f.P)[3:6])
        assert np.all(sig < 0.3 * 1e-5)


def test_solution_misidentified_field_is_rejected() -> None:
    """Validation Test Description: a solution 1° off the estimate (a wrongly identified
    star field) is rejected and counted, the estimate unchanged to the last bit."""
    f = AttitudeMekf(GyroParams())
    f.reset(0, [0, 0, 0, 1], 1e-4)
    f.propagate(50_000_000, [0.0, 0.0, 0.0])
    q0 = f.q_BN_at(None)
    bad = Rotation.from_rotvec([math.radians(1), 0, 0]).as_quat()
    f.update(50_000_000, [AttitudeMeasurement(50_000_000, tuple(bad), 1e-4, "st")])
    assert f.n_rejected == {"st": 1}
    np.testing.assert_array_equal(f.q_BN_at(None), q0)


@pytest.mark.parametrize("scale", [1e-3, 0.3, 5.0])
def test_taylor_exponential_against_scipy_pade(scale: float) -> None:
    """Validation Test Description: the scaled Taylor exponential equals scipy's Padé
    ``expm`` on random 12 × 12 matrices of norm ~ 10⁻³ … 10 to 1e-13 of its largest entry."""
    from scipy.linalg import expm

    from gnc.attitude import _expm_taylor

    M = np.random.default_rng(1).normal(size=(12, 12)) * scale
    ref = expm(M)
    np.testing.assert_allclose(_expm_taylor(M), ref, atol=1e-13 * np.abs(ref).max())
