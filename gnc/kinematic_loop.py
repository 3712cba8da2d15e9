"""A closed pointing loop without the renderer: truth trajectory and attitude dynamics,
a simulated nucleus tracker, the navigation filter (or perfect navigation), guidance,
control and the mode logic, ticking at the camera rate.

It is the GNC half of the orchestrator's tick (DESIGN.md §2) with the image chain replaced
by :class:`gnc.sensors.LosSensor`, so pointing and reacquisition can be tested in seconds.

Assumptions and limitations: the attitude estimate is the truth plus star-tracker noise
(no gyro/star-tracker fusion filter); one exposure per tick, with the exposure at the tick
time and the measurement delivered ``latency_ns`` later; dust impacts (optional) see the
shield at the attitude of the start of each tick.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from gnc.control import Mode, MPCController, PDController, PointingModeManager, tracking_error
from gnc.dust import DustImpact, DustImpactGenerator, DustImpactParams
from gnc.dynamics import (
    AngularImpulse,
    AttitudeDynamics,
    IntegratorSettings,
    SpacecraftParams,
    inertial_momentum_N,
)
from gnc.filter import NavEstimate, NavFilter
from gnc.frames import dcm_from_quat, quat_from_dcm
from gnc.guidance import PointingGuidance, pointing_reference
from gnc.sensors import LosSensor
from gnc.timebase import NS_PER_S
from gnc.trajectory import StraightLineFlyby

__all__ = ["LoopConfig", "LoopRecord", "run_kinematic_loop"]


@dataclass(frozen=True, slots=True)
class LoopConfig:
    flyby: StraightLineFlyby
    t_start_s: float
    t_end_s: float
    params: SpacecraftParams = field(default_factory=SpacecraftParams)
    dt_ns: int = 100_000_000  # control and camera tick [ns]
    controller: Literal["pd", "mpc"] = "pd"
    perfect_navigation: bool = True
    los_sigma_rad: float = 0.0
    latency_ns: int = 0
    kicks: tuple[AngularImpulse, ...] = ()
    dust: DustImpactParams | None = None  # None: no dust impacts
    integrator: IntegratorSettings = field(
        default_factory=lambda: IntegratorSettings("rk", rk_max_step_s=0.025)
    )
    nav_sigma_r_km: float = 20.0
    nav_sigma_v_km_s: float = 0.005
    seed: int = 0


@dataclass(frozen=True, slots=True)
class LoopRecord:
    t_s: NDArray[np.float64]
    boresight_error_rad: NDArray[np.float64]  # true camera +z vs true nucleus direction
    mode: tuple[Mode, ...]
    omega_BN_B: NDArray[np.float64]
    h_B: NDArray[np.float64]
    nav_error_km: NDArray[np.float64]
    nav_min_eig: NDArray[np.float64]  # smallest eigenvalue of the filter covariance
    nav_asymmetry: NDArray[np.float64]  # max |P − Pᵀ|
    impacts: tuple[DustImpact, ...]
    momentum_change_N: NDArray[np.float64]  # H_N(end) − H_N(start) [N m s]
    impulse_sum_N: NDArray[np.float64]  # Σ dcm_NB ΔL over kicks and impacts [N m s]


def _truth_nav(t_ns: int, flyby: StraightLineFlyby) -> NavEstimate:
    r, v = flyby.state_at_ns(t_ns)
    P = tuple(tuple(1e-12 if i == j else 0.0 for j in range(6)) for i in range(6))
    return NavEstimate(t_ns, tuple(r.tolist()), tuple(v.tolist()), P, 0, 0, 0, 0.0)


def run_kinematic_loop(cfg: LoopConfig) -> LoopRecord:
    rng = np.random.default_rng(cfg.seed)
    fb = cfg.flyby
    t0 = round(cfg.t_start_s * NS_PER_S)
    n_ticks = int(round((cfg.t_end_s - cfg.t_start_s) * NS_PER_S / cfg.dt_ns))
    dt_s = cfg.dt_ns / NS_PER_S
    r0, v0 = fb.state_at_ns(t0)
    dcm_RN, w_RN_N, _ = pointing_reference(r0, v0)
    dyn = AttitudeDynamics(cfg.params, cfg.integrator)
    state = dyn.reset(t0, quat_from_dcm(dcm_RN), dcm_RN @ w_RN_N)
    sensor = LosSensor(sigma_rad=cfg.los_sigma_rad, latency_ns=cfg.latency_ns,
                       rng=np.random.default_rng(rng.integers(2**63)))
    sensor.reset(t0)
    nav = NavFilter()
    if not cfg.perfect_navigation:
        P0 = np.diag([cfg.nav_sigma_r_km**2] * 3 + [cfg.nav_sigma_v_km_s**2] * 3)
        x0 = np.concatenate([r0, v0]) + rng.multivariate_normal(np.zeros(6), P0)
        nav.reset(t0, x0[:3], x0[3:], P0)
    guidance = PointingGuidance()
    ctrl = (PDController(cfg.params) if cfg.controller == "pd"
            else MPCController(cfg.params, dt_s=dt_s))
    modes = PointingModeManager()
    modes.reset(t0)
    status = modes.update(t0, True)
    H_start = inertial_momentum_N(cfg.params, state.q_BN, state.omega_BN_B, state.h_B)
    dust = None
    if cfg.dust is not None:
        dust = DustImpactGenerator(cfg.dust, fb.s_hat_N, np.random.default_rng(rng.integers(2**63)))
        dust.reset(t0, r0, v0, state.q_BN)
    impacts: list[DustImpact] = []
    err_prev = 0.0
    rec_t, rec_err, rec_mode, rec_w, rec_h, rec_nav = [], [], [], [], [], []
    rec_eig, rec_asym = [], []
    for k in range(n_ticks):
        t_ns = t0 + k * cfg.dt_ns
        r, _ = fb.state_at_ns(t_ns)
        q_est = (Rotation.from_rotvec(2e-5 * rng.normal(size=3))
                 * Rotation.from_quat(state.q_BN)).as_quat()
        delivered = sensor.update(t_ns, r, state.q_BN, q_est)
        meas = delivered[-1] if delivered else None
        if cfg.perfect_navigation:
            est = _truth_nav(t_ns, fb)
        else:
            est = nav.update(t_ns, meas)
        status = modes.update(t_ns, None if meas is None else meas.valid, err_prev)
        ref = guidance.update(t_ns, est, t_ns, status.offset_C_rad)
        phi, _, _ = tracking_error(state, ref)
        err_prev = float(np.linalg.norm(phi))
        cmd = ctrl.update(t_ns, state, ref, dt_s)
        r1, v1 = fb.state_at_ns(t_ns + cfg.dt_ns)
        impulses = list(cfg.kicks)
        if dust is not None:
            # the attitude at the start of the tick stands for the tick's shield orientation
            new = dust.update(t_ns + cfg.dt_ns, r1, v1, state.q_BN)
            impacts.extend(new)
            impulses.extend(imp.as_impulse() for imp in new)
        state = dyn.update(t_ns + cfg.dt_ns, cmd, impulses=impulses)
        bore_N = dcm_from_quat(state.q_BN)[2]
        cos_e = float(np.clip(-bore_N @ r1 / np.linalg.norm(r1), -1.0, 1.0))
        rec_t.append((t_ns + cfg.dt_ns) / NS_PER_S)
        rec_err.append(math.acos(cos_e))
        rec_mode.append(status.mode)
        rec_w.append(state.omega_BN_B)
        rec_h.append(state.h_B)
        rec_nav.append(float(np.linalg.norm(np.asarray(est.r_BN_N_km) - fb.state_at_ns(
            est.t_ns)[0])))
        P = est.cov
        rec_eig.append(float(np.linalg.eigvalsh(P).min()))
        rec_asym.append(float(np.abs(P - P.T).max()))
    H_end = inertial_momentum_N(cfg.params, state.q_BN, state.omega_BN_B, state.h_B)
    return LoopRecord(np.array(rec_t), np.array(rec_err), tuple(rec_mode), np.array(rec_w),
                      np.array(rec_h), np.array(rec_nav), np.array(rec_eig), np.array(rec_asym),
                      tuple(impacts), H_end - H_start, dyn.impulse_sum_N.copy())
