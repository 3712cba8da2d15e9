"""Attitude control: PD with feed-forward, a casadi MPC within wheel limits, and the
lock-loss → search → reacquisition mode logic.

Tracking error (Schaub & Junkins 2018, §8.2; Basilisk attTrackingError + mrpFeedback):
φ = rotation vector of dcm_BR (B relative to R, B components), ω_BR = ω_BN − dcm_BN ω_RN_N.
The body torque that makes the error dynamics I ω̇_BR = −K φ − P ω_BR is

    L = ω × (I ω + h) + I (dcm_BN ω̇_RN_N − ω × ω_RN_B) − K φ − P ω_BR,

and the wheel motor torque is u = −L (I ω̇ = … − u). Gains K = ωn² I, P = 2ζωn I, so every
axis has the same natural frequency. The MPC keeps the feed-forward and replaces the PD
term by the first move of a quadratic programme over a horizon on the linear error
dynamics (φ̇ = ω_BR, I ω̇_BR = L_fb, zero-order hold), with the per-axis torque and
momentum limits as hard constraints (solved by casadi's qpOASES interface).

Mode logic (``PointingModeManager``): TRACK while the nucleus is measured; after
``lost_after_s`` without a valid LOS → HANDOVER (another camera still measures it) or
SEARCH: a slew to the filter's predicted direction, then, where the filter's covariance
makes the pattern larger than the field, an Archimedean spiral of boresight offsets around
it sized by that covariance, advancing at ``scan_rate_rad_s`` with turns one
``scan_pitch_rad`` apart, and only while the body follows it within ``settle_rad``; a
valid LOS → REACQUIRE, and ``confirm_count`` valid LOS in a row → TRACK (a miss sends it
back to SEARCH). Every change is a :class:`ModeTransition` for the event log.

Assumptions and limitations: small tracking errors in the MPC model (φ ≲ 0.3 rad); the PD
saturates per axis (it does not scale the torque vector), which can bend large slews.
"""

from __future__ import annotations

import enum
import math
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from gnc.dynamics import AttitudeState, SpacecraftParams, WheelTorqueCmd, clip_wheel_torque
from gnc.frames import dcm_from_quat, quat_error_vector
from gnc.guidance import AttitudeReference
from gnc.timebase import NS_PER_S as _NS_PER_S

__all__ = [
    "tracking_error",
    "feedforward_torque",
    "PDController",
    "MPCController",
    "Mode",
    "PointingModeManager",
    "ModeStatus",
    "ModeTransition",
    "tracking_authority_required",
]


def tracking_error(
    state: AttitudeState, ref: AttitudeReference
) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
    """(φ_BR_B, ω_BR_B, ω_RN_B)."""
    dcm_BN = dcm_from_quat(state.q_BN)
    w_r = dcm_BN @ np.asarray(ref.omega_RN_N)
    phi = quat_error_vector(state.q_BN, ref.q_RN)
    return phi, np.asarray(state.omega_BN_B) - w_r, w_r


def feedforward_torque(
    params: SpacecraftParams, state: AttitudeState, ref: AttitudeReference
) -> NDArray[np.float64]:
    """ω × (I ω + h) + I (dcm_BN ω̇_RN_N − ω × ω_RN_B): the torque that keeps B on R."""
    inertia = params.inertia
    w = np.asarray(state.omega_BN_B)
    dcm_BN = dcm_from_quat(state.q_BN)
    w_r = dcm_BN @ np.asarray(ref.omega_RN_N)
    dw_r = dcm_BN @ np.asarray(ref.domega_RN_N)
    return np.cross(w, inertia @ w + np.asarray(state.h_B)) + inertia @ (dw_r - np.cross(w, w_r))


def tracking_authority_required(
    v_rel_km_s: float, miss_km: float, inertia_axis_kg_m2: float
) -> tuple[float, float]:
    """Peak torque [N m] and momentum [N m s] to keep a body-fixed camera on the nucleus
    through a straight-line fly-by: θ(t) = atan(v t / b), so θ̇_max = v/b and
    |θ̈|_max = (3√3/8)(v/b)² (at v t = ±b/√3)."""
    rate = v_rel_km_s / miss_km
    return inertia_axis_kg_m2 * 3 * math.sqrt(3) / 8 * rate * rate, inertia_axis_kg_m2 * rate


@dataclass
class PDController:
    """Module: ``update(t_ns, state, ref, dt_s)`` → WheelTorqueCmd (clipped to the limits)."""

    params: SpacecraftParams = field(default_factory=SpacecraftParams)
    omega_n_rad_s: float = 0.6
    zeta: float = 0.9
    # caps the correction rate in big slews, so that a kick absorbed by the wheels (1°/s on
    # the default body: 8.7 of 15 N m s) leaves momentum to slew back
    max_rate_err_rad_s: float = math.radians(0.5)

    def reset(self, t_ns: int) -> None:
        del t_ns

    def body_torque(self, state: AttitudeState, ref: AttitudeReference) -> NDArray[np.float64]:
        inertia = self.params.inertia
        phi, w_err, _ = tracking_error(state, ref)
        # rate-limited PD: the angle error asks for a correction rate no larger than the cap
        # and than the braking curve √(2 α φ) that half the wheel torque can stop in time
        kp_over_kd = self.omega_n_rad_s / (2 * self.zeta)
        angle = float(np.linalg.norm(phi))
        alpha = 0.5 * self.params.wheel_torque_limit_N_m / float(np.linalg.eigvalsh(inertia)[-1])
        rate = min(kp_over_kd * angle, self.max_rate_err_rad_s, math.sqrt(2 * alpha * angle))
        w_cmd = -rate * phi / angle if angle > 0 else np.zeros(3)
        fb = 2 * self.zeta * self.omega_n_rad_s * inertia @ (w_cmd - w_err)
        return feedforward_torque(self.params, state, ref) + fb

    def update(self, t_ns: int, state: AttitudeState, ref: AttitudeReference,
               dt_s: float) -> WheelTorqueCmd:
        del t_ns
        u = clip_wheel_torque(self.params, -self.body_torque(state, ref), state.h_B, dt_s)
        return WheelTorqueCmd(tuple(float(c) for c in u))


def _condensed_axis(dt_s: float, horizon: int) -> tuple[NDArray, NDArray]:
    """Prediction matrices of a unit-inertia double integrator with ZOH: X = Φ x0 + Γ U,
    X stacked [φ_1, ω_1, …, φ_N, ω_N] (Maciejowski 2002, §2.6)."""
    A = np.array([[1.0, dt_s], [0.0, 1.0]])
    B = np.array([0.5 * dt_s * dt_s, dt_s])
    Phi = np.zeros((2 * horizon, 2))
    Gam = np.zeros((2 * horizon, horizon))
    Ak = np.eye(2)
    for k in range(horizon):
        Ak = A @ Ak
        Phi[2 * k:2 * k + 2] = Ak
        for j in range(k + 1):
            Gam[2 * k:2 * k + 2, j] = np.linalg.matrix_power(A, k - j) @ B
    return Phi, Gam


@dataclass
class MPCController:
    """Linear MPC on the tracking error, torque and momentum limits as hard constraints.

    Per axis (decoupled with the principal inertias; products of inertia enter the
    feed-forward): state (φ, ω_BR), input L_fb, ZOH over the control period, horizon N.
    The QP is condensed (inputs only) and solved by casadi's ``conic`` interface to
    qpOASES; its Hessian is constant, only the gradient and bounds change per call.
    """

    params: SpacecraftParams = field(default_factory=SpacecraftParams)
    dt_s: float = 0.1
    horizon: int = 20
    q_angle: float = 1.0e4
    q_rate: float = 1.0e3
    r_torque: float = 1.0
    _solver: ca.Function = field(init=False, repr=False)

    def __post_init__(self) -> None:
        N, dt = self.horizon, self.dt_s
        Phi, Gam = _condensed_axis(dt, N)
        Q = np.diag(np.tile([self.q_angle, self.q_rate], N))
        inertias = np.diag(self.params.inertia)
        self._G = [Gam / i for i in inertias]
        self._Phi = Phi
        H = np.zeros((3 * N, 3 * N))
        self._F = []
        for a, G in enumerate(self._G):
            H[a * N:(a + 1) * N, a * N:(a + 1) * N] = 2 * (G.T @ Q @ G + self.r_torque * np.eye(N))
            self._F.append(2 * G.T @ Q @ Phi)
        self._H = ca.DM(H)
        self._A = ca.DM(np.kron(np.eye(3), dt * np.tril(np.ones((N, N)))))
        # qpOASES: ~1 ms per solve here against ~7 ms for OSQP on this small dense QP
        self._solver = ca.conic("mpc", "qpoases", {"h": self._H.sparsity(),
                                                   "a": self._A.sparsity()},
                                {"printLevel": "none", "error_on_fail": False})

    def reset(self, t_ns: int) -> None:
        del t_ns

    def feedback_torque(self, phi: NDArray, w_err: NDArray, lff: NDArray,
                        h_B: NDArray) -> NDArray[np.float64]:
        """First move of the QP: L_fb for the current error, feed-forward and momentum."""
        N, dt = self.horizon, self.dt_s
        tau = self.params.wheel_torque_limit_N_m
        h_max = self.params.wheel_momentum_limit_N_m_s
        g = np.concatenate([self._F[a] @ np.array([phi[a], w_err[a]]) for a in range(3)])
        steps = dt * np.arange(1, N + 1)
        # h_k = h0 − dt Σ_{j≤k} (lff + u_j) ∈ [−h_max, h_max]
        lba = np.concatenate([h_B[a] - h_max - steps * lff[a] for a in range(3)])
        uba = np.concatenate([h_B[a] + h_max - steps * lff[a] for a in range(3)])
        lba = np.minimum(lba, uba)
        lbx = np.repeat(-tau - lff, N)
        ubx = np.repeat(tau - lff, N)
        sol = self._solver(h=self._H, g=g, a=self._A, lba=lba, uba=uba, lbx=lbx, ubx=ubx)
        u = np.asarray(sol["x"]).ravel()
        return u.reshape(3, N)[:, 0]

    def update(self, t_ns: int, state: AttitudeState, ref: AttitudeReference,
               dt_s: float | None = None) -> WheelTorqueCmd:
        del t_ns
        phi, w_err, _ = tracking_error(state, ref)
        tau = self.params.wheel_torque_limit_N_m
        lff = np.clip(feedforward_torque(self.params, state, ref), -tau, tau)
        l_fb = self.feedback_torque(phi, w_err, lff, np.asarray(state.h_B))
        u = clip_wheel_torque(self.params, -(lff + l_fb), state.h_B, dt_s or self.dt_s)
        return WheelTorqueCmd(tuple(float(c) for c in u))


class Mode(enum.Enum):
    TRACK = "track"
    HANDOVER = "handover"
    SEARCH = "search"
    REACQUIRE = "reacquire"


@dataclass(frozen=True, slots=True)
class ModeStatus:
    t_ns: int
    mode: Mode
    offset_C_rad: tuple[float, float]  # search offset handed to guidance
    time_in_mode_s: float
    search_radius_rad: float = 0.0  # the search pattern's extent (0: stare at the prediction)


@dataclass(frozen=True, slots=True)
class ModeTransition:
    """One mode change, for the run's event log (``events.jsonl``)."""

    t_ns: int
    event: str  # lock_lost, handover, search, reacquiring, relocked, search_again
    previous: Mode
    mode: Mode
    detail: dict[str, float]


@dataclass
class PointingModeManager:
    """Lock-loss → search → reacquisition state machine (a Basilisk-style module).

    ``update(t_ns, los_valid, attitude_error_rad, search_sigma_rad, other_valid)``:

    - TRACK while the guiding camera measures the nucleus. After ``lost_after_s`` without
      its valid LOS: HANDOVER when another camera (a wide-angle one) still delivers a valid
      LOS — the filter is fed by it and guidance keeps the guiding camera on the predicted
      direction — else SEARCH.
    - SEARCH: the boresight is first slewed to the filter's predicted direction (offset 0);
      the pattern's extent is ``search_n_sigma`` × the predicted direction's σ
      (``search_sigma_rad``, from the filter's covariance, :func:`gnc.guidance.los_sigma_rad`),
      capped at ``max_search_radius_rad``. Inside ``stare_radius_rad`` (half the field less a
      margin) there is nothing to sweep: it stares. Beyond, an Archimedean spiral of offsets
      advancing at ``scan_rate_rad_s`` with turns ``scan_pitch_rad`` apart, only while the
      body follows within ``settle_rad``, restarting from the centre at the pattern's edge.
      Without a covariance (``search_sigma_rad`` None) the spiral is unbounded up to the cap.
    - a valid LOS → REACQUIRE, ``confirm_count`` in a row → TRACK (a miss → SEARCH).
    """

    lost_after_s: float = 0.3
    confirm_count: int = 3
    scan_rate_rad_s: float = math.radians(1.0)
    scan_pitch_rad: float = math.radians(3.5)  # < FOV (5°) so the spiral leaves no gaps
    settle_rad: float = math.radians(0.5)
    search_n_sigma: float = 3.0
    stare_radius_rad: float = math.radians(1.5)  # 5° field: 2.5° half-field less a margin
    max_search_radius_rad: float = math.radians(20.0)
    _mode: Mode = field(init=False, default=Mode.TRACK)
    _t_mode_ns: int = field(init=False, default=0)
    _t_last_valid_ns: int = field(init=False, default=0)
    _t_lost_ns: int = field(init=False, default=0)
    _valid_run: int = field(init=False, default=0)
    _spiral_angle: float = field(init=False, default=0.0)
    _t_prev_ns: int = field(init=False, default=0)
    _radius: float = field(init=False, default=0.0)
    _transitions: list[ModeTransition] = field(init=False, default_factory=list)

    def reset(self, t_ns: int) -> None:
        self._mode = Mode.TRACK
        self._t_mode_ns = self._t_last_valid_ns = self._t_prev_ns = self._t_lost_ns = int(t_ns)
        self._valid_run = 0
        self._spiral_angle = 0.0
        self._radius = 0.0
        self._transitions = []

    def pop_transitions(self) -> list[ModeTransition]:
        """The mode changes since the last call (oldest first)."""
        out, self._transitions = self._transitions, []
        return out

    def _enter(self, mode: Mode, t_ns: int, event: str, **detail: float) -> None:
        self._transitions.append(ModeTransition(t_ns, event, self._mode, mode, detail))
        self._mode, self._t_mode_ns = mode, t_ns
        if mode is Mode.SEARCH:
            self._spiral_angle = 0.0

    def _pattern_radius(self, search_sigma_rad: float | None) -> float:
        if search_sigma_rad is None:
            return self.max_search_radius_rad
        r = self.search_n_sigma * float(search_sigma_rad)
        return 0.0 if r <= self.stare_radius_rad else min(r, self.max_search_radius_rad)

    def _spiral_offset(self, dt_s: float) -> tuple[float, float]:
        # Archimedean spiral ρ = a θ; arc speed ≈ a θ θ̇ (for θ ≫ 1), so θ̇ = v/(a·max(θ, 1))
        if self._radius <= 0.0:
            return 0.0, 0.0
        a = self.scan_pitch_rad / (2 * math.pi)
        self._spiral_angle += self.scan_rate_rad_s * dt_s / (a * max(self._spiral_angle, 1.0))
        if a * self._spiral_angle > self._radius:
            self._spiral_angle = 0.0  # the pattern's edge: sweep it again from the centre
        rho = a * self._spiral_angle
        return rho * math.cos(self._spiral_angle), rho * math.sin(self._spiral_angle)

    def update(self, t_ns: int, los_valid: bool | None,
               attitude_error_rad: float = 0.0, search_sigma_rad: float | None = None,
               other_valid: bool = False) -> ModeStatus:
        """``los_valid``: True/False for a LOS of the guiding camera delivered this tick, None
        if none arrived. ``attitude_error_rad``: the controller's current error to the
        (offset) reference; the spiral advances only while the body keeps up with it.
        ``search_sigma_rad``: 1σ of the predicted nucleus direction (sizes the search).
        ``other_valid``: another camera delivered a valid nucleus LOS this tick."""
        t_ns = int(t_ns)
        dt_s = (t_ns - self._t_prev_ns) / _NS_PER_S
        self._t_prev_ns = t_ns
        if los_valid:
            self._t_last_valid_ns = t_ns
            self._valid_run += 1
        elif los_valid is False:
            self._valid_run = 0
        lost_s = (t_ns - self._t_last_valid_ns) / _NS_PER_S
        sigma = math.nan if search_sigma_rad is None else float(search_sigma_rad)
        if self._mode is Mode.TRACK and lost_s > self.lost_after_s:
            self._t_lost_ns = self._t_last_valid_ns
            if other_valid:
                self._enter(Mode.HANDOVER, t_ns, "handover", sigma_deg=math.degrees(sigma))
            else:
                self._radius = self._pattern_radius(search_sigma_rad)
                self._enter(Mode.SEARCH, t_ns, "lock_lost", sigma_deg=math.degrees(sigma),
                            search_radius_deg=math.degrees(self._radius))
        elif self._mode is Mode.HANDOVER:
            if los_valid:
                self._enter(Mode.REACQUIRE, t_ns, "reacquiring")
                self._valid_run = 1
            elif not other_valid and lost_s > self.lost_after_s:
                self._radius = self._pattern_radius(search_sigma_rad)
                self._enter(Mode.SEARCH, t_ns, "search", sigma_deg=math.degrees(sigma),
                            search_radius_deg=math.degrees(self._radius))
        elif self._mode is Mode.SEARCH and los_valid:
            self._enter(Mode.REACQUIRE, t_ns, "reacquiring")
            self._valid_run = 1
        elif self._mode is Mode.REACQUIRE:
            if los_valid is False:
                self._radius = self._pattern_radius(search_sigma_rad)
                self._enter(Mode.SEARCH, t_ns, "search_again", sigma_deg=math.degrees(sigma),
                            search_radius_deg=math.degrees(self._radius))
            elif self._valid_run >= self.confirm_count:
                self._enter(Mode.TRACK, t_ns, "relocked",
                            lost_s=(t_ns - self._t_lost_ns) / _NS_PER_S)
        if self._mode is Mode.SEARCH and search_sigma_rad is not None:
            # the pattern follows the covariance as it grows while the filter coasts
            self._radius = max(self._radius, self._pattern_radius(search_sigma_rad))
        offset = (0.0, 0.0)
        if self._mode is Mode.SEARCH:
            if attitude_error_rad > self.settle_rad:
                dt_s = 0.0
            offset = self._spiral_offset(dt_s)
        radius = self._radius if self._mode is Mode.SEARCH else 0.0
        return ModeStatus(
            t_ns, self._mode, offset, (t_ns - self._t_mode_ns) / _NS_PER_S, radius
        )
