"""Pointing guidance: the boresight on the predicted nucleus direction, with feed-forward.

For a spacecraft at r (relative to the nucleus) moving at v, the nucleus direction is
û = −r/|r| and it turns about ĥ = r × v/|r × v| at ω = (r × v)/|r|², with
ω̇ = −2 (r·v)/|r|⁴ (r × v) for constant v (differentiate ω; r × v is constant on a
straight line). The reference frame R is the body frame that puts +z_C on û (camera
mounting dcm_CB) with +y_C along ĥ, so the reference turns about one fixed axis through
closest approach and has no roll singularity there. Latency compensation: the state is
propagated to the next exposure mid-time before û is formed.

Search offsets (lock lost): the reference can be tilted off the predicted direction by a
small rotation (x, y in the camera frame) so a search pattern sweeps the field.

The angular uncertainty of the predicted direction (:func:`los_sigma_rad`) sizes the search
pattern after a loss of lock: the position covariance projected on the plane perpendicular to
the line of sight, its larger semi-axis over the range (σ_θ = √λ_max(Π P_rr Π)/|r|,
Π = I − ûûᵀ), combined in quadrature with the attitude knowledge σ.

Assumptions and limitations: constant relative velocity over the prediction horizon; a
head-on approach (r ∥ v) falls back to a fixed roll hint, where the roll is arbitrary.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy.spatial.transform import Rotation

from gnc.filter import NavEstimate
from gnc.frames import dcm_boresight, quat_from_dcm
from gnc.timebase import NS_PER_S as _NS_PER_S

__all__ = ["AttitudeReference", "PointingGuidance", "los_sigma_rad", "pointing_reference"]


@dataclass(frozen=True, slots=True)
class AttitudeReference:
    """Desired body attitude (output message; Basilisk's AttRefMsg)."""

    t_ns: int  # [ns] time the reference holds for
    q_RN: tuple[float, float, float, float]
    omega_RN_N: tuple[float, float, float]  # [rad/s]
    domega_RN_N: tuple[float, float, float]  # [rad/s²]


def pointing_reference(
    r_BN_N: ArrayLike, v_BN_N: ArrayLike, dcm_CB: ArrayLike | None = None,
    offset_C_rad: ArrayLike = (0.0, 0.0),
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(dcm_RN, ω_RN_N, ω̇_RN_N) that point +z_C at the nucleus with +y_C along r × v.

    ``offset_C_rad`` (small rotations about x_C, y_C) tilts the boresight for searching.
    """
    r = np.asarray(r_BN_N, dtype=np.float64)
    v = np.asarray(v_BN_N, dtype=np.float64)
    rr = float(r @ r)
    h = np.cross(r, v)
    hn = float(np.linalg.norm(h))
    u = -r / np.sqrt(rr)
    if hn <= 1e-12 * np.sqrt(rr) * max(float(np.linalg.norm(v)), 1e-300):
        hint = np.array([0.0, 0.0, 1.0]) if abs(u[2]) < 0.9 else np.array([1.0, 0.0, 0.0])
        dcm_CN = dcm_boresight(u, hint)
    else:
        dcm_CN = dcm_boresight(u, h / hn)
    off = np.asarray(offset_C_rad, dtype=np.float64)
    if np.any(off != 0):
        tilt = Rotation.from_rotvec([off[0], off[1], 0.0]).as_matrix()
        dcm_CN = tilt.T @ dcm_CN
    omega = h / rr
    domega = -2.0 * float(r @ v) / (rr * rr) * h
    dcm_RN = dcm_CN if dcm_CB is None else np.asarray(dcm_CB, dtype=np.float64).T @ dcm_CN
    return dcm_RN, omega, domega


def los_sigma_rad(
    r_BN_N_km: ArrayLike, P_rr_km2: ArrayLike, attitude_sigma_rad: float = 0.0
) -> float:
    """1σ angular uncertainty [rad] of the nucleus direction −r/|r| (larger semi-axis).

    >>> round(los_sigma_rad([0.0, -1000.0, 0.0], [[4.0, 0, 0], [0, 100.0, 0], [0, 0, 1.0]]), 6)
    0.002
    """
    r = np.asarray(r_BN_N_km, dtype=np.float64)
    P = np.asarray(P_rr_km2, dtype=np.float64)
    if r.shape != (3,) or P.shape != (3, 3):
        raise ValueError(f"los_sigma_rad expected r (3,) and P (3, 3); got {r.shape}, {P.shape}")
    rn = float(np.linalg.norm(r))
    u = r / rn
    proj = np.eye(3) - np.outer(u, u)
    lam = float(np.linalg.eigvalsh(proj @ (0.5 * (P + P.T)) @ proj)[-1])
    return float(np.hypot(np.sqrt(max(lam, 0.0)) / rn, attitude_sigma_rad))


@dataclass
class PointingGuidance:
    """Module: ``update(t_ns, nav, t_exposure_ns, offset_C_rad)`` → AttitudeReference at
    the exposure time (latency compensated), from the navigation estimate."""

    dcm_CB: NDArray[np.float64] = field(default_factory=lambda: np.eye(3))

    def reset(self, t_ns: int) -> None:
        del t_ns  # stateless; kept for the module lifecycle

    def update(
        self, t_ns: int, nav: NavEstimate, t_exposure_ns: int | None = None,
        offset_C_rad: ArrayLike = (0.0, 0.0),
    ) -> AttitudeReference:
        t_target = int(t_ns if t_exposure_ns is None else t_exposure_ns)
        dt = (t_target - nav.t_ns) / _NS_PER_S
        v = np.asarray(nav.v_BN_N_km_s)
        r = np.asarray(nav.r_BN_N_km) + dt * v
        dcm_RN, w, dw = pointing_reference(r, v, self.dcm_CB, offset_C_rad)
        return AttitudeReference(
            t_target,
            tuple(float(c) for c in quat_from_dcm(dcm_RN)),
            tuple(float(c) for c in w),
            tuple(float(c) for c in dw),
        )
