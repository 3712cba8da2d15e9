"""Attitude from matched star vectors: the SVD solution of Wahba's problem, with covariance.

Given unit vectors ``b_i`` measured in the camera frame C and their catalogue directions
``r_i`` in N, find ``dcm_CN`` minimising the weighted loss
``Σ a_i |b_i − dcm_CN r_i|²`` (Wahba 1965). The SVD method (Markley 1988, "Attitude
determination using vector observations and the singular value decomposition", J. Astronaut.
Sci. 36(3)) is exact and robust for any number ≥ 2 of non-parallel vectors. The covariance of
the small-angle attitude error (rotation vector, C frame) follows the QUEST measurement model
(Shuster & Oh 1981): ``P_θθ = [Σ (1/σ_i²)(I − b_i b_iᵀ)]⁻¹``.

Assumptions and limitations: each measurement error is isotropic about its vector with
standard deviation ``σ_i`` [rad] (true for centroid noise of a round PSF near the boresight);
the covariance is the first-order (Cramér–Rao) one and ignores catalogue errors.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

__all__ = ["AttitudeSolution", "solve_wahba"]


@dataclass(frozen=True, slots=True)
class AttitudeSolution:
    """Solved attitude: ``q_CN`` scalar last, ``cov_rad2`` the 3×3 error covariance [rad²]
    of the rotation vector in C, ``residuals_rad`` the angle between each measured and
    rotated catalogue vector."""

    q_CN: NDArray[np.float64]
    dcm_CN: NDArray[np.float64]
    cov_rad2: NDArray[np.float64]
    residuals_rad: NDArray[np.float64]


def solve_wahba(
    b_C: NDArray[np.float64], r_N: NDArray[np.float64], sigma_rad: NDArray[np.float64] | float
) -> AttitudeSolution:
    """Solve Wahba's problem by SVD (Markley 1988) and return the attitude and covariance.

    ``b_C`` and ``r_N`` are (n, 3) unit vectors, n ≥ 2 and not all parallel; ``sigma_rad``
    the per-vector angular measurement error [rad] (scalar or (n,)).

    >>> b = np.array([[0.0, 0.0, 1.0], [0.1, 0.0, 0.995]]); b /= np.linalg.norm(b, axis=1)[:, None]
    >>> sol = solve_wahba(b, b, 1e-5)
    >>> bool(np.allclose(sol.dcm_CN, np.eye(3)))
    True
    """
    b = np.asarray(b_C, dtype=np.float64)
    r = np.asarray(r_N, dtype=np.float64)
    if b.ndim != 2 or b.shape[1] != 3 or b.shape != r.shape or b.shape[0] < 2:
        raise ValueError(
            f"solve_wahba expected two (n, 3) arrays of matching shape with n >= 2; "
            f"got b_C {b.shape} and r_N {r.shape}"
        )
    sigma = np.broadcast_to(np.asarray(sigma_rad, dtype=np.float64), (b.shape[0],))
    a = 1.0 / sigma**2
    B = (a[:, None] * b).T @ r  # attitude profile matrix Σ a_i b_i r_iᵀ
    U, _, Vt = np.linalg.svd(B)
    d = np.linalg.det(U) * np.linalg.det(Vt)
    dcm_CN = U @ np.diag([1.0, 1.0, d]) @ Vt
    info = np.zeros((3, 3))
    for ai, bi in zip(a, b, strict=True):
        info += ai * (np.eye(3) - np.outer(bi, bi))
    if np.linalg.cond(info) > 1e12:
        raise ValueError(
            "solve_wahba expected at least two non-parallel vectors; the information "
            f"matrix is singular (condition {np.linalg.cond(info):.3g})"
        )
    cov = np.linalg.inv(info)
    cov = 0.5 * (cov + cov.T)
    rotated = r @ dcm_CN.T
    cosang = np.clip(np.sum(rotated * b, axis=1), -1.0, 1.0)
    residuals = np.arccos(cosang)
    q = Rotation.from_matrix(dcm_CN).as_quat(canonical=True)
    return AttitudeSolution(q_CN=q, dcm_CN=dcm_CN, cov_rad2=cov, residuals_rad=residuals)
