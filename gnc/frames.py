"""Frame letters and quaternion helpers shared by every GNC module.

Frame legend (DESIGN.md §3, Basilisk naming: ``r_BN_N`` is the position of B relative to
N with components in N; ``dcm_BN`` maps N components to B components):

- **N** comet-centred inertial: ICRF/EME2000 axes, nucleus at the origin.
- **B** spacecraft body: origin at the centre of mass.
- **C** camera: +z boresight, +x right, +y down (OpenCV). ``dcm_CB`` is the mounting.
- **R** reference (desired) frame produced by guidance; the controller drives B → R.
- **S** Sun: only its direction ``s_hat_N`` (unit vector nucleus → Sun) is used.

Quaternions are Hamilton, scalar last ``[x, y, z, w]``, as scipy's ``Rotation``; ``q_BN`` has
``dcm_BN = Rotation.from_quat(q_BN).as_matrix()``.

Assumptions and limitations: rotations only (no translation between frame origins beyond
what the names say); helpers accept a single (3,)/(4,) vector unless stated.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

__all__ = [
    "FRAME_LEGEND",
    "dcm_from_quat",
    "quat_from_dcm",
    "quat_multiply",
    "quat_normalise",
    "quat_error_angle_rad",
    "quat_error_vector",
    "skew",
    "tangent_basis",
    "dcm_boresight",
]

FRAME_LEGEND: dict[str, str] = {
    "N": "comet-centred inertial (ICRF axes, nucleus at the origin)",
    "B": "spacecraft body (origin at the centre of mass)",
    "C": "camera (+z boresight, +x right, +y down; OpenCV)",
    "R": "reference attitude from guidance",
    "S": "Sun (direction only: s_hat_N, nucleus to Sun)",
}


def dcm_from_quat(q: ArrayLike) -> NDArray[np.float64]:
    """``dcm_XY`` from ``q_XY`` (scalar last); accepts (4,) or (N, 4)."""
    return Rotation.from_quat(np.asarray(q, dtype=np.float64)).as_matrix()


def quat_from_dcm(dcm: ArrayLike) -> NDArray[np.float64]:
    """``q_XY`` (scalar last, w ≥ 0) from ``dcm_XY``."""
    return Rotation.from_matrix(np.asarray(dcm, dtype=np.float64)).as_quat(canonical=True)


def quat_multiply(q_a: ArrayLike, q_b: ArrayLike) -> NDArray[np.float64]:
    """Composition with the DCM convention: ``dcm(q_AC) = dcm(q_AB) @ dcm(q_BC)``.

    ``q_AC = quat_multiply(q_AB, q_BC)``; scipy's ``Rotation.__mul__`` composes the same way.
    """
    return (Rotation.from_quat(q_a) * Rotation.from_quat(q_b)).as_quat()


def quat_normalise(q: ArrayLike) -> NDArray[np.float64]:
    """Unit quaternion with the same direction (no sign change, so trajectories stay smooth)."""
    q = np.asarray(q, dtype=np.float64)
    return q / np.linalg.norm(q, axis=-1, keepdims=True)


def quat_error_angle_rad(q_BN: ArrayLike, q_RN: ArrayLike) -> float:
    """Principal rotation angle between two attitudes [rad], in [0, π]."""
    r = Rotation.from_quat(q_BN) * Rotation.from_quat(q_RN).inv()
    return float(r.magnitude())


def quat_error_vector(q_BN: ArrayLike, q_RN: ArrayLike) -> NDArray[np.float64]:
    """Rotation vector of ``dcm_BR = dcm_BN dcm_RN^T`` in B components [rad].

    Small-angle meaning: B is rotated from R by this vector (Markley & Crassidis 2014, §2.9).
    """
    r = Rotation.from_quat(q_BN) * Rotation.from_quat(q_RN).inv()
    # dcm_BR maps R to B; its passive rotation vector is minus scipy's active one
    return -r.as_rotvec()


def skew(v: ArrayLike) -> NDArray[np.float64]:
    """Cross-product matrix: ``skew(a) @ b == np.cross(a, b)``."""
    x, y, z = np.asarray(v, dtype=np.float64)
    return np.array([[0.0, -z, y], [z, 0.0, -x], [-y, x, 0.0]])


def tangent_basis(u: ArrayLike) -> NDArray[np.float64]:
    """Two unit vectors (rows of a (…, 2, 3) array) spanning the plane perpendicular to ``u``.

    The helper axis is the coordinate axis least aligned with ``u``, so there is no pole:
    the basis is well conditioned for every direction. Accepts (3,) or (N, 3).
    """
    u = np.asarray(u, dtype=np.float64)
    single = u.ndim == 1
    u = np.atleast_2d(u)
    u = u / np.linalg.norm(u, axis=-1, keepdims=True)
    helper = np.zeros_like(u)
    helper[np.arange(u.shape[0]), np.argmin(np.abs(u), axis=-1)] = 1.0
    e1 = np.cross(u, helper)
    e1 /= np.linalg.norm(e1, axis=-1, keepdims=True)
    e2 = np.cross(u, e1)
    out = np.stack([e1, e2], axis=-2)
    return out[0] if single else out


def dcm_boresight(boresight_N: ArrayLike, y_hint_N: ArrayLike) -> NDArray[np.float64]:
    """``dcm_CN`` whose +z_C is ``boresight_N`` and whose +y_C is as close to ``y_hint_N``.

    Rows are the C axes in N components. Raises if the hint is parallel to the boresight.
    """
    z = np.asarray(boresight_N, dtype=np.float64)
    z = z / np.linalg.norm(z)
    hint = np.asarray(y_hint_N, dtype=np.float64)
    x = np.cross(hint, z)
    norm = np.linalg.norm(x)
    if norm < 1e-12 * max(np.linalg.norm(hint), 1e-300):
        raise ValueError(
            f"the roll hint must not be parallel to the boresight; got hint {hint} and "
            f"boresight {z}"
        )
    x /= norm
    y = np.cross(z, x)
    return np.stack([x, y, z])
