"""Tests of gnc.frames: quaternion helpers and the pole-free tangent basis."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.spatial.transform import Rotation

from gnc.frames import (
    FRAME_LEGEND,
    dcm_boresight,
    dcm_from_quat,
    quat_error_angle_rad,
    quat_error_vector,
    quat_multiply,
    skew,
    tangent_basis,
)

unit_vectors = st.tuples(st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1)).filter(
    lambda v: np.linalg.norm(v) > 1e-3
)


@settings(deadline=None, max_examples=60)
@given(u=unit_vectors)
def test_tangent_basis_orthonormal_everywhere(u: tuple[float, float, float]) -> None:
    """Validation Test Description: for any direction (coordinate axes included, the poles
    of an RA/Dec parametrisation) the basis [e1, e2, û] is orthonormal and right-handed to
    1e-12."""
    uu = np.asarray(u) / np.linalg.norm(u)
    E = tangent_basis(uu)
    M = np.vstack([E, uu])
    np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-12)
    assert np.linalg.det(M) == pytest.approx(1.0, abs=1e-12)


def test_tangent_basis_at_the_axes() -> None:
    """Validation Test Description: exactly at ±x, ±y, ±z the basis is orthonormal (1e-15)."""
    for u in np.vstack([np.eye(3), -np.eye(3)]):
        E = tangent_basis(u)
        np.testing.assert_allclose(E @ E.T, np.eye(2), atol=1e-15)
        np.testing.assert_allclose(E @ u, 0.0, atol=1e-15)


def test_quaternion_helpers_against_matrix_algebra() -> None:
    """Validation Test Description: dcm(q_AC) = dcm(q_AB) dcm(q_BC) for quat_multiply; the
    error vector of B rotated by a small +φ from R (dcm_BR = I − [φ×] to first order) is φ
    (to 1e-9 rad for |φ| = 1e-4); its norm is the error angle; skew(a) b = a × b."""
    q_ab = Rotation.from_euler("xyz", [10, 20, 30], degrees=True).as_quat()
    q_bc = Rotation.from_euler("zyx", [-40, 5, 60], degrees=True).as_quat()
    np.testing.assert_allclose(dcm_from_quat(quat_multiply(q_ab, q_bc)),
                               dcm_from_quat(q_ab) @ dcm_from_quat(q_bc), atol=1e-14)
    phi = np.array([1e-4, -2e-5, 3e-5])
    q_RN = Rotation.from_euler("y", 33, degrees=True).as_quat()
    dcm_BN = (np.eye(3) - skew(phi)) @ dcm_from_quat(q_RN)
    q_BN = Rotation.from_matrix(dcm_BN).as_quat()
    np.testing.assert_allclose(quat_error_vector(q_BN, q_RN), phi, atol=1e-9)
    assert quat_error_angle_rad(q_BN, q_RN) == pytest.approx(np.linalg.norm(phi), rel=1e-4)
    a, b = np.array([1.0, 2.0, 3.0]), np.array([-2.0, 0.5, 4.0])
    np.testing.assert_allclose(skew(a) @ b, np.cross(a, b), atol=0)
    assert set(FRAME_LEGEND) == {"N", "B", "C", "R", "S"}


def test_dcm_boresight_refuses_parallel_hint() -> None:
    """Validation Test Description: a roll hint parallel to the boresight is refused with a
    sentence naming both vectors; otherwise +z_C is the boresight (1e-15)."""
    with pytest.raises(ValueError, match="parallel"):
        dcm_boresight([0.0, 0.0, 2.0], [0.0, 0.0, 1.0])
    c = dcm_boresight([0.0, 3.0, 0.0], [0.0, 0.0, 1.0])
    np.testing.assert_allclose(c[2], [0.0, 1.0, 0.0], atol=1e-15)
