"""The measurement step of an exposure: a DPU report turned into what navigation consumes.

A navigation camera's comet centre of brightness becomes a line-of-sight measurement in N
(gnc.los_measurement_from_centroid), referred to the DPU's own star attitude when it has
one and there are no star trackers, else to the attitude estimator's (the star trackers'
fused attitude, whose error every camera shares); a report without a comet, or with only
the coma in view (``LockState.COMA_ONLY``), is an invalid LOS, so that the pointing mode
manager sees the loss. A nucleus LOS is delivered only from a nucleus lock
(``NUCLEUS_LOCKS``): while the DPU is still acquiring, the candidate's CoB is recorded but
its LOS is pushed as invalid. A star tracker's valid attitude
becomes an attitude measurement with the Liebe (2002) σ of its star count. Both are pushed
into the camera's latency line, stamped with the exposure mid-time. With the Gauss–Markov
navigation errors (harness.orchestrator.nav_errors) an attitude also carries its QUEST
covariance and a LOS its CoB bias and attitude-error covariance.

Inputs: the unit, the report, the truth attitude and position of the frame it is for.
Output: a :class:`Measured` — the CoB and the errors against the truth (for telemetry).

Assumptions and limitations: only the first NSO is used (the DPU sorts by flux).
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from dpu_interfaces.protocol import LockState, Telemetry
from dpu_interfaces.protocol.messages import NUCLEUS_LOCKS
from gnc import los_measurement_from_centroid
from gnc.filter import AttitudeMeasurement, LosMeasurement
from harness.orchestrator.cameras import star_tracker_sigma_rad
from harness.orchestrator.nav_errors import AttitudeKnowledge, LosErrorsAt, quest_cov_B
from harness.orchestrator.units import CameraUnit

__all__ = ["Measured", "measure"]

_NAN = math.nan
#: the body attitude a LOS without its own star solution is referred to, at a time
AttitudeAt = Callable[[int, Any], NDArray[np.float64]]


@dataclass(frozen=True, slots=True)
class Measured:
    """What one report gave, and its errors against the truth."""

    cob: tuple[float, float, float, float] = (_NAN, _NAN, _NAN, _NAN)  # x, y [px], flux, SNR
    los_err_rad: float = _NAN  # [rad] LOS measurement to the truth
    dpu_att_err_rad: float = _NAN  # [rad] the DPU's star attitude to the truth


def _dpu_attitude_error(dcm_CB: NDArray[np.float64], tm: Telemetry, q_BN_true: Any) -> float:
    dcm_CN_true = dcm_CB @ Rotation.from_quat(q_BN_true).as_matrix()
    dq = Rotation.from_matrix(dcm_CN_true) * Rotation.from_quat(tm.q_CN).inv()
    return float(dq.magnitude())


def _push_attitude(u: CameraUnit, tm: Telemetry, t_meas: int, quest_cov: bool) -> None:
    cam = u.cam
    dcm_BN_m = cam.dcm_CB.T @ Rotation.from_quat(tm.q_CN).as_matrix()
    sigma = star_tracker_sigma_rad(
        cam.dpu.star_centroid_sigma_px,
        cam.intrinsics.width_px,
        cam.intrinsics.fov_x_rad,
        len(tm.stars),
    )
    q_BN_m = tuple(float(c) for c in Rotation.from_matrix(dcm_BN_m).as_quat())
    cov_B = quest_cov_B(cam, tm) if quest_cov else None
    u.latency.push(t_meas, AttitudeMeasurement(t_meas, q_BN_m, sigma, u.name, cov_B=cov_B))


def _los_attitude(
    u: CameraUnit, tm: Telemetry, t_meas: int, q_BN_true: Any,
    att: AttitudeKnowledge | None, attitude_at: AttitudeAt,
) -> NDArray[np.float64]:
    """q_CN the LOS is referred to: the DPU's own star solution when valid and there are no
    star trackers; else the body attitude the estimator (or knowledge noise) gives."""
    if tm.q_valid and att is None:
        return np.asarray(tm.q_CN)
    # with star trackers the LOS is referred to their fused attitude: a navigation camera's
    # own star solution in the coma is the weaker one
    q_BN_est = attitude_at(t_meas, q_BN_true)
    dcm_est = u.cam.dcm_CB @ Rotation.from_quat(q_BN_est).as_matrix()
    return Rotation.from_matrix(dcm_est).as_quat()


def _push_los(
    u: CameraUnit, tm: Telemetry, t_meas: int, q_CN_meas: NDArray[np.float64],
    common_sigma_rad: float, locked: bool, error_fields: dict[str, Any],
) -> LosMeasurement:
    """The LOS of the first NSO, pushed valid only when ``locked`` (returned as measured)."""
    cam = u.cam
    nso = tm.nsos[0]
    meas = los_measurement_from_centroid(
        t_meas, nso.x_px, nso.y_px, cam.intrinsics.K, q_CN_meas, cam.dpu.centroid_sigma_px
    )
    # the star trackers' attitude error is shared by every camera (common_sigma_rad)
    meas = dataclasses.replace(
        meas, source=u.name, common_sigma_rad=common_sigma_rad, **error_fields
    )
    # a nucleus LOS only from a nucleus lock; while acquiring, the candidate's CoB is
    # recorded but not delivered
    u.latency.push(t_meas, meas if locked else dataclasses.replace(meas, valid=False))
    return meas


def measure(
    u: CameraUnit,
    tm: Telemetry,
    t_meas: int,
    q_BN_true: Any,
    r: NDArray[np.float64],
    att: AttitudeKnowledge | None,
    attitude_at: AttitudeAt,
    los_errors: LosErrorsAt,
    quest_cov: bool,
) -> Measured:
    """Push the measurement of report ``tm`` (exposed at ``t_meas``) into ``u``'s latency
    line; ``q_BN_true`` and ``r`` are the truth of the frame the report is for;
    ``los_errors`` gives a LOS's persistent-error fields, ``quest_cov`` whether an attitude
    carries its QUEST covariance."""
    att_err = _NAN
    if tm.q_valid:
        att_err = _dpu_attitude_error(u.cam.dcm_CB, tm, q_BN_true)
    if u.cam.role == "star_tracker":
        if tm.q_valid:
            _push_attitude(u, tm, t_meas, quest_cov)
        return Measured(dpu_att_err_rad=att_err)
    if tm.nsos and tm.lock_state is not LockState.COMA_ONLY:
        q_CN_meas = _los_attitude(u, tm, t_meas, q_BN_true, att, attitude_at)
        locked = tm.lock_state in NUCLEUS_LOCKS
        meas = _push_los(
            u, tm, t_meas, q_CN_meas, 0.0 if att is None else att.sigma_rad, locked,
            los_errors(u.cam, t_meas),
        )
        u_true_N = -r / np.linalg.norm(r)
        los_err = _NAN
        if locked:
            los_err = float(math.acos(float(np.clip(np.dot(meas.u_N, u_true_N), -1.0, 1.0))))
        nso = tm.nsos[0]
        return Measured((nso.x_px, nso.y_px, nso.flux_dn, nso.snr), los_err, att_err)
    u.latency.push(t_meas, LosMeasurement(t_meas, (0.0, 0.0, 1.0), 1.0, False, u.name))
    return Measured(dpu_att_err_rad=att_err)
