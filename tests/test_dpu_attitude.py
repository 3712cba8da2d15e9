"""Tests of the SVD Wahba solver and its covariance."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from dpu_interfaces.sim.attitude import solve_wahba

ARCSEC = np.pi / 180 / 3600


def _field(n: int, rng: np.random.Generator, half_fov_rad: float = 0.044) -> np.ndarray:
    xy = rng.uniform(-half_fov_rad, half_fov_rad, size=(n, 2))
    b = np.concatenate([xy, np.ones((n, 1))], axis=1)
    return b / np.linalg.norm(b, axis=1, keepdims=True)


def test_attitude_against_scipy_align_vectors() -> None:
    """Validation Test Description: with noisy star vectors the SVD solution must equal
    scipy's independent Rotation.align_vectors (Kabsch) solution of the same weighted
    Wahba problem to 1e-9 rad."""
    rng = np.random.default_rng(5)
    truth = Rotation.random(random_state=2)
    b = _field(12, rng)
    r = truth.inv().apply(b)
    b_noisy = b + rng.normal(0, 5 * ARCSEC, b.shape)
    b_noisy /= np.linalg.norm(b_noisy, axis=1, keepdims=True)
    sigma = rng.uniform(2, 8, 12) * ARCSEC
    sol = solve_wahba(b_noisy, r, sigma)
    ref, _ = Rotation.align_vectors(b_noisy, r, weights=1 / sigma**2)
    diff = (Rotation.from_matrix(sol.dcm_CN) * ref.inv()).magnitude()
    assert diff < 1e-9


def test_attitude_covariance_against_monte_carlo() -> None:
    """Validation Test Description: the QUEST covariance (Shuster & Oh 1981) must match the
    sample covariance of the attitude error over 400 noisy solves: each diagonal σ within
    15 % (the 95 % sampling band of a σ from 400 samples is ±7 %)."""
    rng = np.random.default_rng(11)
    truth = Rotation.from_quat([0.1, -0.3, 0.2, 0.9])
    b = _field(8, rng)
    r = truth.inv().apply(b)
    sig = 3 * ARCSEC
    errs = []
    for _ in range(400):
        noise = rng.normal(0, sig, b.shape)
        noise -= np.sum(noise * b, axis=1, keepdims=True) * b  # tangent-plane noise
        bn = b + noise
        bn /= np.linalg.norm(bn, axis=1, keepdims=True)
        sol = solve_wahba(bn, r, sig)
        errs.append((Rotation.from_matrix(sol.dcm_CN) * truth.inv()).as_rotvec())
    sample = np.cov(np.array(errs).T)
    np.testing.assert_allclose(np.sqrt(np.diag(sample)), np.sqrt(np.diag(sol.cov_rad2)), rtol=0.15)
    # About the boresight is the weak axis of a narrow field.
    assert sol.cov_rad2[2, 2] > 10 * sol.cov_rad2[0, 0]


def test_attitude_rejects_bad_input() -> None:
    """Validation Test Description: one vector, mismatched shapes or parallel vectors must
    raise a ValueError naming what was expected."""
    b = np.array([[0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="n >= 2"):
        solve_wahba(b, b, 1e-5)
    with pytest.raises(ValueError, match="matching shape"):
        solve_wahba(np.eye(3), np.eye(3)[:2], 1e-5)
    par = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 1.0]])
    with pytest.raises(ValueError, match="non-parallel"):
        solve_wahba(par, par, 1e-5)
