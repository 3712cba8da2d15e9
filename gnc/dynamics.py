"""Rigid-body attitude dynamics with reaction wheels, integrated with casadi.

Equations (Markley & Crassidis 2014, eqs. 3.147 and 2.88; DESIGN.md §7), with ``h_B`` the
wheels' angular momentum in body components and ``u_B`` the motor torque on the wheels:

    I ω̇ = −ω × (I ω + h) − (u − f) + τ_ext,    ḣ = u − f,    f = c_f · h (viscous friction)
    q̇_BN = −½ [ω_BN_B, 0] ⊗ q_BN   (Hamilton, scalar last, q_BN maps N to B)

The quaternion derivative also carries the term λ(1 − qᵀq)q, which vanishes on the unit
sphere (so it does not bias the dynamics there) and pulls integration drift back to it;
the output is then renormalised. Integration: casadi's CVODES (BDF/Adams with relative and
absolute tolerances) or casadi's fixed-step RK4 with a maximum step; time is scaled to
[0, 1] with Δt as a parameter so one compiled integrator serves every step length.

Dust impacts and scripted kicks are instantaneous angular impulses ΔL: Δω = I⁻¹ ΔL at the
impact time, with the wheel momentum unchanged (the impulse acts on the structure).

Assumptions and limitations: three orthogonal wheels along the body axes (a pyramid
would add a 3×4 distribution matrix); wheel torque is clipped to its limit and further so
the momentum stays inside its limit over the step (a wheel at its limit can only unload);
no flexible modes, no fuel slosh; friction is viscous only (no Coulomb/stiction).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import casadi as ca
import numpy as np
from numpy.typing import ArrayLike, NDArray

from gnc.frames import dcm_from_quat
from gnc.timebase import NS_PER_S

__all__ = [
    "SpacecraftParams",
    "IntegratorSettings",
    "TIGHT",
    "AttitudeState",
    "WheelTorqueCmd",
    "AngularImpulse",
    "AttitudeDynamics",
    "attitude_rhs",
    "clip_wheel_torque",
    "body_kinetic_energy_J",
    "inertial_momentum_N",
]

# λ of the norm-restoring term [1/s]: mild so CVODES stays non-stiff, and at most 1/(2h) for
# RK4 so that λh stays inside RK4's stability interval (|λh| < 2.78)
_QUAT_STAB_PER_S = 1.0

Vec3 = tuple[float, float, float]


@dataclass(frozen=True, slots=True)
class SpacecraftParams:
    """Mass properties and wheel limits. Defaults: a Comet Interceptor–sized body."""

    inertia_kg_m2: tuple[Vec3, Vec3, Vec3] = (
        (500.0, 0.0, 0.0),
        (0.0, 450.0, 0.0),
        (0.0, 0.0, 400.0),
    )
    wheel_torque_limit_N_m: float = 0.2  # [N m] per wheel
    wheel_momentum_limit_N_m_s: float = 15.0  # [N m s] per wheel
    wheel_friction_per_s: float = 0.0  # [1/s] viscous: friction torque = c_f · h

    def __post_init__(self) -> None:
        inertia = np.asarray(self.inertia_kg_m2, dtype=np.float64)
        if inertia.shape != (3, 3) or not np.allclose(inertia, inertia.T):
            raise ValueError(f"inertia_kg_m2 must be a symmetric 3×3 matrix, got {inertia}")
        if np.linalg.eigvalsh(inertia).min() <= 0:
            raise ValueError(f"inertia_kg_m2 must be positive definite, got {inertia}")
        if self.wheel_torque_limit_N_m <= 0 or self.wheel_momentum_limit_N_m_s <= 0:
            raise ValueError(
                "wheel limits must be positive; got torque "
                f"{self.wheel_torque_limit_N_m} N m, momentum {self.wheel_momentum_limit_N_m_s}"
            )

    @property
    def inertia(self) -> NDArray[np.float64]:
        return np.asarray(self.inertia_kg_m2, dtype=np.float64)


@dataclass(frozen=True, slots=True)
class IntegratorSettings:
    """The accuracy/cost knob: CVODES tolerances or the RK4 maximum step."""

    method: Literal["cvodes", "rk"] = "cvodes"
    rtol: float = 1e-10
    atol: float = 1e-12
    rk_max_step_s: float = 0.05  # [s]

    def __post_init__(self) -> None:
        if self.method not in ("cvodes", "rk"):
            raise ValueError(f"method must be 'cvodes' or 'rk', got {self.method!r}")
        if min(self.rtol, self.atol, self.rk_max_step_s) <= 0:
            raise ValueError(
                f"tolerances and step must be positive; got rtol {self.rtol}, atol "
                f"{self.atol}, rk_max_step_s {self.rk_max_step_s}"
            )


TIGHT = IntegratorSettings("cvodes", rtol=1e-13, atol=1e-15)


@dataclass(frozen=True, slots=True)
class AttitudeState:
    """Truth attitude state (output message)."""

    t_ns: int  # [ns]
    q_BN: tuple[float, float, float, float]  # scalar last
    omega_BN_B: Vec3  # [rad/s]
    h_B: Vec3  # [N m s] wheel momentum

    def as_vector(self) -> NDArray[np.float64]:
        return np.concatenate([self.q_BN, self.omega_BN_B, self.h_B]).astype(np.float64)


@dataclass(frozen=True, slots=True)
class WheelTorqueCmd:
    """Motor torque on the wheels, body components (input message) [N m]."""

    u_B_N_m: Vec3 = (0.0, 0.0, 0.0)


@dataclass(frozen=True, slots=True)
class AngularImpulse:
    """An instantaneous angular impulse on the structure (dust impact or scripted kick)."""

    t_ns: int  # [ns]
    dL_B_N_m_s: Vec3  # [N m s], body components


def _symbolic_rhs(params: SpacecraftParams) -> tuple[ca.SX, ca.SX, ca.SX]:
    x = ca.SX.sym("x", 10)
    p = ca.SX.sym("p", 8)  # u (3), tau_ext (3), dt (1), λ (1)
    q, w, h = x[0:4], x[4:7], x[7:10]
    u, tau, dt, lam = p[0:3], p[3:6], p[6], p[7]
    inertia = ca.DM(params.inertia)
    friction = params.wheel_friction_per_s * h
    u_net = u - friction
    w_dot = ca.solve(inertia, -ca.cross(w, inertia @ w + h) - u_net + tau)
    qv, qw = q[0:3], q[3]
    # q̇ = −½ [ω,0] ⊗ q (Hamilton product) plus the norm-restoring term
    q_dot = ca.vertcat(-0.5 * (qw * w + ca.cross(w, qv)), 0.5 * ca.dot(w, qv))
    q_dot += lam * (1.0 - ca.dot(q, q)) * q
    rhs = ca.vertcat(q_dot, w_dot, u_net)
    return x, p, dt * rhs


def attitude_rhs(
    params: SpacecraftParams, x: ArrayLike, u_B: ArrayLike, tau_ext_B: ArrayLike
) -> NDArray[np.float64]:
    """State derivative ``[q̇, ω̇, ḣ]`` in numpy (for tests and linearisation)."""
    x = np.asarray(x, dtype=np.float64)
    q, w, h = x[0:4], x[4:7], x[7:10]
    inertia = params.inertia
    u_net = np.asarray(u_B, dtype=np.float64) - params.wheel_friction_per_s * h
    w_dot = np.linalg.solve(inertia, -np.cross(w, inertia @ w + h) - u_net + tau_ext_B)
    q_dot = np.concatenate([-0.5 * (q[3] * w + np.cross(w, q[:3])), [0.5 * w @ q[:3]]])
    q_dot += _QUAT_STAB_PER_S * (1.0 - q @ q) * q
    return np.concatenate([q_dot, w_dot, u_net])


def clip_wheel_torque(
    params: SpacecraftParams, u_B: ArrayLike, h_B: ArrayLike, dt_s: float
) -> NDArray[np.float64]:
    """The commanded torque limited to ±τ_max and so that |h| ≤ h_max after ``dt_s``."""
    u = np.clip(np.asarray(u_B, dtype=np.float64), -params.wheel_torque_limit_N_m,
                params.wheel_torque_limit_N_m)
    h = np.asarray(h_B, dtype=np.float64)
    h_max = params.wheel_momentum_limit_N_m_s
    if dt_s > 0:
        u = np.clip(u, (-h_max - h) / dt_s, (h_max - h) / dt_s)
    return u


def body_kinetic_energy_J(params: SpacecraftParams, omega_BN_B: ArrayLike) -> float:
    """½ ωᵀ I ω [J] (conserved torque-free when the wheel momentum is constant)."""
    w = np.asarray(omega_BN_B, dtype=np.float64)
    return 0.5 * float(w @ params.inertia @ w)


def inertial_momentum_N(
    params: SpacecraftParams, q_BN: ArrayLike, omega_BN_B: ArrayLike, h_B: ArrayLike
) -> NDArray[np.float64]:
    """System angular momentum in N components, dcm_BNᵀ (I ω + h) [N m s]."""
    H_B = params.inertia @ np.asarray(omega_BN_B) + np.asarray(h_B)
    return dcm_from_quat(q_BN).T @ H_B


@dataclass
class AttitudeDynamics:
    """Truth attitude propagator (a Basilisk-style module).

    ``reset(t_ns, ...)`` sets the state; ``update(t_ns, cmd, tau_ext_B, impulses)``
    integrates from the previous time to ``t_ns`` holding the wheel torque and external
    torque constant, applying every impulse whose time falls in (t_prev, t_ns] at its time.
    """

    params: SpacecraftParams = field(default_factory=SpacecraftParams)
    settings: IntegratorSettings = field(default_factory=IntegratorSettings)
    _x: NDArray[np.float64] = field(init=False, repr=False)
    _t_ns: int = field(init=False, default=0)
    _cache: dict[int, ca.Function] = field(init=False, repr=False, default_factory=dict)
    # Σ dcm_NB(t_i) ΔL_i of the impulses applied since reset [N m s], for momentum budgets
    impulse_sum_N: NDArray[np.float64] = field(init=False, repr=False,
                                               default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        self._x = np.array([0, 0, 0, 1.0, 0, 0, 0, 0, 0, 0])
        self._sym = _symbolic_rhs(self.params)
        self._inertia_inv = np.linalg.inv(self.params.inertia)

    def _integrator(self, dt_s: float) -> ca.Function:
        s = self.settings
        if s.method == "cvodes":
            key = 0
            opts = {"abstol": s.atol, "reltol": s.rtol, "max_num_steps": 1_000_000}
        else:
            key = max(1, math.ceil(dt_s / s.rk_max_step_s - 1e-9))
            opts = {"number_of_finite_elements": key}
        if key not in self._cache:
            x, p, ode = self._sym
            self._cache[key] = ca.integrator(
                f"attitude_{s.method}_{key}", s.method, {"x": x, "p": p, "ode": ode},
                0.0, 1.0, opts,
            )
        return self._cache[key]

    def propagate(
        self, x: ArrayLike, u_B: ArrayLike, tau_ext_B: ArrayLike, dt_s: float
    ) -> NDArray[np.float64]:
        """State after ``dt_s`` seconds with constant torques (no clipping, no impulses)."""
        x = np.asarray(x, dtype=np.float64)
        if dt_s <= 0:
            return x.copy()
        lam = _QUAT_STAB_PER_S
        if self.settings.method == "rk":
            steps = max(1, math.ceil(dt_s / self.settings.rk_max_step_s - 1e-9))
            lam = min(lam, 0.5 * steps / dt_s)
        p = np.concatenate([np.asarray(u_B, float), np.asarray(tau_ext_B, float), [dt_s, lam]])
        out = np.asarray(self._integrator(dt_s)(x0=x, p=p)["xf"]).ravel()
        out[0:4] /= np.linalg.norm(out[0:4])
        return out

    def reset(
        self,
        t_ns: int,
        q_BN: ArrayLike = (0.0, 0.0, 0.0, 1.0),
        omega_BN_B: ArrayLike = (0.0, 0.0, 0.0),
        h_B: ArrayLike = (0.0, 0.0, 0.0),
    ) -> AttitudeState:
        q = np.asarray(q_BN, dtype=np.float64)
        if q.shape != (4,) or abs(np.linalg.norm(q) - 1.0) > 1e-9:
            raise ValueError(f"q_BN must be a unit quaternion [x, y, z, w], got {q_BN!r}")
        self._t_ns = int(t_ns)
        self._x = np.concatenate([q, np.asarray(omega_BN_B, float), np.asarray(h_B, float)])
        self.impulse_sum_N = np.zeros(3)
        return self.state

    @property
    def state(self) -> AttitudeState:
        x = self._x
        return AttitudeState(
            self._t_ns,
            tuple(float(c) for c in x[0:4]),
            tuple(float(c) for c in x[4:7]),
            tuple(float(c) for c in x[7:10]),
        )

    def update(
        self,
        t_ns: int,
        cmd: WheelTorqueCmd = WheelTorqueCmd(),
        tau_ext_B: ArrayLike = (0.0, 0.0, 0.0),
        impulses: Sequence[AngularImpulse] = (),
    ) -> AttitudeState:
        t_ns = int(t_ns)
        if t_ns < self._t_ns:
            raise ValueError(f"time must not go backwards: at {self._t_ns} ns, asked {t_ns} ns")
        dt_total = (t_ns - self._t_ns) / NS_PER_S
        u = clip_wheel_torque(self.params, cmd.u_B_N_m, self._x[7:10], dt_total)
        pending = sorted(
            (imp for imp in impulses if self._t_ns < imp.t_ns <= t_ns), key=lambda i: i.t_ns
        )
        t_cur = self._t_ns
        x = self._x
        for imp in pending:
            x = self.propagate(x, u, tau_ext_B, (imp.t_ns - t_cur) / NS_PER_S)
            x = x.copy()
            dL_B = np.asarray(imp.dL_B_N_m_s, dtype=np.float64)
            x[4:7] += self._inertia_inv @ dL_B
            self.impulse_sum_N = self.impulse_sum_N + dcm_from_quat(x[0:4]).T @ dL_B
            t_cur = imp.t_ns
        self._x = self.propagate(x, u, tau_ext_B, (t_ns - t_cur) / NS_PER_S)
        self._t_ns = t_ns
        return self.state
