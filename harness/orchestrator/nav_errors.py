"""The navigation error models of the loop (gnc issue #21): what a measurement carries about
its own persistent errors, for the fused filter's Gauss–Markov states.

- a star tracker's attitude carries its QUEST covariance from the stars it locked
  (:func:`quest_cov_B`, in B), which the MEKF weighs it with;
- a navigation camera's LOS carries the CoB bias the centroid error model predicts at the
  estimated geometry (gnc.centroid_error), and the covariance of the attitude it is referred
  to, persistent for the star trackers' update period (the MEKF's), or white without star
  trackers (:meth:`LosErrorModel.fields`).

``nav_errors="white"`` (the earlier treatment) builds none of this: the attitude estimator
resets to each tracker solution and a LOS's errors are white.

Inputs: the report (stars), the camera, the last navigation estimate and the attitude
estimator. Output: keyword fields of gnc.filter.AttitudeMeasurement / LosMeasurement.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from dpu_interfaces.protocol import Telemetry
from gnc import NavEstimate
from gnc.attitude import AttitudeMekf
from gnc.centroid_error import IN_LOOP, CentroidErrorModel
from gnc.filter import AttitudeEstimator
from gnc.sensors import GyroParams, quest_covariance
from gnc.timebase import NS_PER_S
from harness.orchestrator.cameras import ResolvedCamera
from harness.scenario import Scenario
from renderer.nucleus import equivalent_radius_km
from renderer.scene import Scene

__all__ = [
    "NAV_ERRORS",
    "AttitudeKnowledge",
    "LosErrorModel",
    "LosErrorsAt",
    "attitude_estimator",
    "los_error_model",
    "quest_cov_B",
]

#: the navigation error treatments an Orchestrator accepts
NAV_ERRORS = ("gauss_markov", "white")
#: the star trackers' fused attitude: the MEKF (Gauss–Markov errors) or the reset-to-tracker
#: estimator (white)
AttitudeKnowledge = AttitudeEstimator | AttitudeMekf
#: a LOS's error fields for a camera at an exposure time (empty: white errors)
LosErrorsAt = Callable[[ResolvedCamera, int], dict[str, Any]]


def quest_cov_B(cam: ResolvedCamera, tm: Telemetry) -> tuple[float, ...] | None:
    """The tracker's QUEST covariance from its locked stars, in B, row-major (None: too
    few stars)."""
    if len(tm.stars) < 2:
        return None
    K = cam.intrinsics.K
    b = np.array([[(s.x_px - K[0, 2]) / K[0, 0], (s.y_px - K[1, 2]) / K[1, 1], 1.0]
                  for s in tm.stars])
    P_C = quest_covariance(b, cam.dpu.star_centroid_sigma_px / float(K[0, 0]))
    return tuple(float(c) for c in (cam.dcm_CB.T @ P_C @ cam.dcm_CB).ravel())


@dataclass(frozen=True, slots=True)
class LosErrorModel:
    """The CoB bias model at the scene's comet and the persistence of the attitude error."""

    cob: CentroidErrorModel
    s_hat_N: NDArray[np.float64]  # Sun direction
    activity: float  # the coma's activity
    r_nucleus_km: float  # [km] the nucleus's equivalent radius
    att_tau_s: float  # [s] the star trackers' shortest update period (0: none)
    knowledge_sigma_rad: float  # [rad] attitude knowledge 1σ without star trackers

    def fields(
        self, ifov_rad: float, est: NavEstimate, att: AttitudeKnowledge | None, t_meas: int
    ) -> dict[str, Any]:
        """A LOS's error fields at the estimate ``est`` for a camera of ``ifov_rad``."""
        fields: dict[str, Any] = self.cob.los_fields(
            est.r_BN_N_km, est.v_BN_N_km_s, self.s_hat_N, self.activity, self.r_nucleus_km,
            ifov_rad,
        )
        if isinstance(att, AttitudeMekf):
            try:
                cov = att.cov_N_at(t_meas)
            except KeyError:
                cov = att.cov_N_at(None)
            fields["common_cov_N"] = tuple(float(c) for c in cov.ravel())
            fields["common_tau_s"] = self.att_tau_s
        else:
            sig = self.knowledge_sigma_rad
            fields["common_cov_N"] = tuple(float(c) for c in (sig**2 * np.eye(3)).ravel())
        return fields


def attitude_estimator(
    nav_errors: str, cams: tuple[ResolvedCamera, ...]
) -> AttitudeKnowledge | None:
    """The star trackers' attitude estimator (None: no star tracker)."""
    if not any(c.role == "star_tracker" for c in cams):
        return None
    return AttitudeMekf(GyroParams()) if nav_errors == "gauss_markov" else AttitudeEstimator()


def los_error_model(
    nav_errors: str, sc: Scenario, cams: tuple[ResolvedCamera, ...], scene: Scene
) -> LosErrorModel | None:
    """The LOS error model of ``nav_errors`` (None: white errors)."""
    if nav_errors != "gauss_markov":
        return None
    trackers = [c.period_ns for c in cams if c.role == "star_tracker"]
    return LosErrorModel(
        IN_LOOP,
        scene.sun.s_hat_N,
        scene.comet.coma.activity,
        equivalent_radius_km(scene.comet.nucleus),
        min(trackers) / NS_PER_S if trackers else 0.0,
        sc.gnc.attitude_knowledge_sigma_rad,
    )
