"""The GNC stage: the measurements due at a tick → navigation filter → guidance → control.

1. the latency lines release the measurements whose delivery time has come (LOS from the
   navigation cameras, attitudes from the star trackers);
2. the attitude estimator takes the star-tracker attitudes; the fused navigation filter the
   LOS (gnc.filter.FusedNavFilter) — or, with ``perfect_navigation``, the truth;
3. the pointing mode manager (gnc.control.PointingModeManager: track, hand-over, search,
   reacquisition) takes the guiding camera's lock, another camera's lock (hand-over) and
   the filter's σ of the predicted nucleus direction (gnc.guidance.los_sigma_rad, which
   sizes the search); its transitions are events;
4. guidance points the boresight of the first healthy navigation camera (NAVCAMs before
   wide-angle ones) at the nucleus predicted at the state's own time, with the search
   offset of the pointing mode manager; the controller turns it into wheel torques;
5. after the truth stage, :meth:`GncStage.propagate` carries the attitude estimator over the
   tick on the gyro.

Inputs: the tick time, the truth position/velocity (only for perfect navigation), the truth
attitude (for the tracking error and the gyro). Output: a :class:`GncOutput`.

The stage lends the expose stage what a measurement needs from navigation: the attitude a
LOS is referred to (:meth:`GncStage.attitude_at`) and, with the Gauss–Markov error models
(harness.orchestrator.nav_errors), a LOS's persistent-error fields at the filter's last
estimate (:meth:`GncStage.los_error_fields`).

Events: a guide-camera switch; navigation carried on by another camera after a failure; a
recovered camera's first valid LOS; the pointing mode's lock loss, hand-over, search and
reacquisition (``lock_lost``, ``handover``, ``search``, ``search_again``, ``reacquiring``,
``relocked``).

Assumptions and limitations: without star trackers the attitude a LOS is referred to (when
the DPU has no star solution) is the truth with the configured knowledge noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gnc import MPCController, NavEstimate, PDController, PointingGuidance, PointingModeManager
from gnc.control import ModeStatus, tracking_error
from gnc.dynamics import AttitudeState, WheelTorqueCmd
from gnc.filter import AttitudeMeasurement, FusedNavFilter, LosMeasurement
from gnc.guidance import los_sigma_rad
from gnc.sensors import Gyro
from gnc.timebase import NS_PER_S
from harness.orchestrator.cameras import ResolvedCamera
from harness.orchestrator.events import EventLog
from harness.orchestrator.nav_errors import AttitudeKnowledge, LosErrorModel
from harness.orchestrator.truth import TruthAt
from harness.orchestrator.units import CameraUnit
from harness.scenario import Scenario

__all__ = ["GncOutput", "GncStage", "guide_index", "pointing_modes"]

_PERFECT_VAR = 1e-12  # [km², km²/s²] the covariance of a perfect navigation estimate


@dataclass(frozen=True, slots=True)
class GncOutput:
    """What the GNC stage decided at a tick."""

    est: NavEstimate
    cmd: WheelTorqueCmd
    status: ModeStatus
    tracking_error_rad: float  # [rad] truth attitude to the guidance reference
    n_los_delivered: int
    n_los_valid: int
    meas_valid: bool | None  # None: no LOS delivered this tick
    att_err_rad: float  # [rad] attitude estimate to the truth (NaN: no estimator)


def _navigation_order(units: list[CameraUnit]) -> list[int]:
    """Indices of the navigation cameras, NAVCAMs before wide-angle ones."""
    return [i for i, u in enumerate(units) if u.cam.role == "navcam"] + [
        i for i, u in enumerate(units) if u.cam.role == "wide"
    ]


def guide_index(units: list[CameraUnit], t_ns: int, current: int | None) -> int:
    """The first healthy navigation camera, NAVCAMs before wide-angle ones (``current``, or
    the first NAVCAM, when none is healthy)."""
    order = _navigation_order(units)
    for i in order:
        if units[i].down(t_ns) is None:
            return i
    return order[0] if current is None else current


def pointing_modes(units: list[CameraUnit]) -> PointingModeManager:
    """The pointing mode manager sized by the field of view of the first navigation camera
    (the guide until start-up checks the cameras' health)."""
    # stare inside 60 % of the guiding camera's half-field; spiral turns 0.7 field apart
    fov = units[_navigation_order(units)[0]].cam.intrinsics.fov_x_rad
    return PointingModeManager(scan_pitch_rad=0.7 * fov, stare_radius_rad=0.3 * fov)


@dataclass
class GncStage:
    """Navigation, guidance and control, with the attitude knowledge they rely on."""

    sc: Scenario
    units: list[CameraUnit]
    nav: FusedNavFilter
    guidance: PointingGuidance
    ctrl: PDController | MPCController
    modes: PointingModeManager
    att: AttitudeKnowledge | None  # the star trackers' fused attitude (None: no tracker)
    gyro: Gyro
    rng_attitude: np.random.Generator  # attitude knowledge noise without star trackers
    events: EventLog
    los_errors: LosErrorModel | None = None  # persistent LOS errors (None: white)
    nav_last: NavEstimate | None = field(init=False, default=None)  # the filter's last
    guide: int = field(init=False)  # index of the camera guidance points
    err_prev: float = field(init=False, default=0.0)  # [rad] last tracking error
    awaiting: list[tuple[str, int]] = field(init=False, default_factory=list)

    def __post_init__(self) -> None:
        self.guide = _navigation_order(self.units)[0]  # until start-up checks their health
        self.guidance.dcm_CB = self.units[self.guide].cam.dcm_CB

    # ------------------------------------------------------------------ attitude knowledge
    def q_est_BN(self, q_BN: Any) -> NDArray[np.float64]:
        """The truth attitude with the configured knowledge noise (no star trackers)."""
        sigma = self.sc.gnc.attitude_knowledge_sigma_rad
        noise = Rotation.from_rotvec(sigma * self.rng_attitude.normal(size=3))
        return (noise * Rotation.from_quat(q_BN)).as_quat()

    def attitude_at(self, t_ns: int, q_BN_true: Any) -> NDArray[np.float64]:
        """The body attitude a LOS without its own star solution is referred to."""
        if self.att is None:
            return self.q_est_BN(q_BN_true)
        try:
            return self.att.q_BN_at(t_ns)
        except KeyError:
            return self.att.q_BN_at(None)

    def los_error_fields(self, cam: ResolvedCamera, t_meas: int) -> dict[str, Any]:
        """A LOS's persistent-error fields (nav_errors: CoB bias at the filter's last
        estimate, the attitude covariance it is referred to); empty: white errors."""
        if self.los_errors is None or self.nav_last is None:
            return {}
        return self.los_errors.fields(cam.intrinsics.ifov_rad, self.nav_last, self.att, t_meas)

    # ------------------------------------------------------------------ lifecycle
    def select_guide(self, t_ns: int) -> None:
        """The guide camera at the start (no event)."""
        self.guide = guide_index(self.units, t_ns, None)
        self.guidance.dcm_CB = self.units[self.guide].cam.dcm_CB

    def reset(
        self, t0_ns: int, r0: NDArray[np.float64], v0: NDArray[np.float64], q_BN: Any,
        rng_nav: np.random.Generator,
    ) -> None:
        """Filter (with its initial error drawn from ``rng_nav``), modes, attitude estimator."""
        g = self.sc.gnc
        if g.perfect_navigation:
            self.nav_last = self.nav.reset(t0_ns, r0, v0, np.diag([_PERFECT_VAR] * 6))
        else:
            P0 = np.diag([g.nav_sigma_r_km**2] * 3 + [g.nav_sigma_v_km_s**2] * 3)
            x0 = np.concatenate([r0, v0]) + rng_nav.multivariate_normal(np.zeros(6), P0)
            self.nav_last = self.nav.reset(t0_ns, x0[:3], x0[3:], P0)
        self.modes.reset(t0_ns)
        self.modes.update(t0_ns, True)
        if self.att is not None:
            self.att.reset(t0_ns, self.q_est_BN(q_BN), g.attitude_knowledge_sigma_rad)
            self.gyro.reset(t0_ns)
        self.err_prev = 0.0
        self.awaiting = []

    def note_failures(self, t_ns: int, new_events: list[dict[str, Any]]) -> None:
        """Cameras that failed this tick: who carries navigation on is an event to come."""
        for e in new_events:
            if e["event"] == "failed":
                self.awaiting.append((e["camera"], t_ns))

    # ------------------------------------------------------------------ the stage
    def _ready(self, t_ns: int) -> tuple[list[LosMeasurement], list[AttitudeMeasurement]]:
        ready_los: list[LosMeasurement] = []
        ready_att: list[AttitudeMeasurement] = []
        for u in self.units:
            for m in u.latency.pop_ready(t_ns):
                (ready_att if isinstance(m, AttitudeMeasurement) else ready_los).append(m)
        return ready_los, ready_att

    def _estimate(
        self, t_ns: int, ready_los: list[LosMeasurement], r: NDArray, v: NDArray
    ) -> NavEstimate:
        est = self.nav_last = self.nav.update(t_ns, ready_los)
        if self.sc.gnc.perfect_navigation:
            cov = tuple(map(tuple, np.diag([_PERFECT_VAR] * 6)))
            est = NavEstimate(t_ns, tuple(r.tolist()), tuple(v.tolist()), cov, 0, 0, 0, 0.0)
        return est

    def _switch_guide(self, t_ns: int) -> None:
        guide = guide_index(self.units, t_ns, self.guide)
        if guide != self.guide:
            self.events.add(
                t_ns, "guide_switch", self.units[guide].name, previous=self.units[self.guide].name
            )
            self.guide = guide
            self.guidance.dcm_CB = self.units[guide].cam.dcm_CB

    def _pointing_mode(
        self, t_ns: int, ready_los: list[LosMeasurement], est: NavEstimate
    ) -> ModeStatus:
        """The reacquisition mode: the guiding camera's lock (None: no LOS of it this tick),
        another camera's lock (hand-over), the filter's σ of the nucleus direction (sizes
        the search); its transitions are logged against the guiding camera."""
        g_name = self.units[self.guide].name
        g_los = [m for m in ready_los if m.source == g_name]
        status = self.modes.update(
            t_ns,
            None if not g_los else any(m.valid for m in g_los),
            self.err_prev,
            los_sigma_rad(
                est.r_BN_N_km, est.cov[:3, :3], self.sc.gnc.attitude_knowledge_sigma_rad
            ),
            any(m.valid and m.source != g_name for m in ready_los),
        )
        for tr in self.modes.pop_transitions():
            self.events.add(
                tr.t_ns, tr.event, g_name, previous=tr.previous.value, mode=tr.mode.value,
                **tr.detail,
            )
        return status

    def update(self, now: TruthAt, dt_ns: int) -> GncOutput:
        """Measurements due at ``now`` → estimate → pointing mode → reference at ``now`` →
        torque (the truth is used only for perfect navigation and the tracking error)."""
        t_ns, state = now.t_ns, now.state
        ready_los, ready_att = self._ready(t_ns)
        if self.att is not None:
            self.att.update(t_ns, ready_att)
        valid_los = [m for m in ready_los if m.valid]
        meas_valid: bool | None = None if not ready_los else bool(valid_los)
        self._note_reacquisitions(t_ns, valid_los)
        est = self._estimate(t_ns, ready_los, now.r, now.v)
        self._switch_guide(t_ns)
        status = self._pointing_mode(t_ns, ready_los, est)
        # the reference at the state's own time: its rate and acceleration feed-forward
        # carry the body to the next exposure (a reference for t + dt here led the nucleus
        # by ω_LOS·dt, 0.8° at CA at 5 Hz)
        ref = self.guidance.update(t_ns, est, t_ns, status.offset_C_rad)
        phi, _, _ = tracking_error(state, ref)
        self.err_prev = float(np.linalg.norm(phi))
        cmd = self.ctrl.update(t_ns, state, ref, dt_ns / NS_PER_S)
        att_err = math.nan
        if self.att is not None:
            dq = Rotation.from_quat(self.att.q_BN_at(None)) * Rotation.from_quat(state.q_BN).inv()
            att_err = float(dq.magnitude())
        return GncOutput(
            est, cmd, status, self.err_prev, len(ready_los), len(valid_los), meas_valid, att_err
        )

    def propagate(self, t1_ns: int, before: AttitudeState, after: AttitudeState) -> None:
        """The attitude estimator carried to ``t1_ns`` on the gyro (mean truth rate)."""
        if self.att is not None:
            w_mean = 0.5 * (np.asarray(before.omega_BN_B) + np.asarray(after.omega_BN_B))
            g = self.gyro.update(t1_ns, w_mean)
            self.att.propagate(t1_ns, g.omega_B_rad_s)

    def _note_reacquisitions(self, t_ns: int, valid: list[LosMeasurement]) -> None:
        """Events: navigation carried on by another camera after a failure; a recovered
        camera's first valid LOS."""
        for m in valid:
            for item in list(self.awaiting):
                failed, t_fail = item
                if m.source != failed and m.t_ns >= t_fail:
                    self.events.add(
                        t_ns,
                        "navigation_on",
                        m.source,
                        after_failure_of=failed,
                        delay_s=(t_ns - t_fail) / NS_PER_S,
                    )
                    self.awaiting.remove(item)
            for u in self.units:
                if u.await_reacquisition and m.source == u.name:
                    u.await_reacquisition = False
                    self.events.add(t_ns, "reacquired", u.name)
