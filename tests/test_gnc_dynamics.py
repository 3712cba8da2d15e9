"""Tests of gnc.dynamics: rigid body with reaction wheels integrated with casadi."""

from __future__ import annotations

import numpy as np
import pytest
from _rigid_body import H0, Q0, W0, reference_tumble
from scipy.spatial.transform import Rotation

from gnc.dynamics import (
    TIGHT,
    AngularImpulse,
    AttitudeDynamics,
    IntegratorSettings,
    SpacecraftParams,
    WheelTorqueCmd,
    body_kinetic_energy_J,
    inertial_momentum_N,
)

S = 1_000_000_000
def test_torque_free_conservation_against_invariants() -> None:
    """Validation Test Description: torque-free with constant wheel momentum, ½ωᵀIω and the
    inertial angular momentum dcm_NB(Iω + h) are invariants (Markley & Crassidis §3.3); at the
    TIGHT CVODES setting over 1000 s in 10 s steps both hold to 1e-9 relative and |q| stays
    within 1e-12 of 1 at every step."""
    params = SpacecraftParams()
    dyn = AttitudeDynamics(params, TIGHT)
    st = dyn.reset(0, Q0, W0, H0)
    t0_energy = body_kinetic_energy_J(params, st.omega_BN_B)
    H0_N = inertial_momentum_N(params, st.q_BN, st.omega_BN_B, st.h_B)
    for k in range(1, 101):
        st = dyn.update(k * 10 * S)
        assert abs(np.linalg.norm(st.q_BN) - 1.0) < 1e-12
    energy = body_kinetic_energy_J(params, st.omega_BN_B)
    H_N = inertial_momentum_N(params, st.q_BN, st.omega_BN_B, st.h_B)
    assert abs(energy / t0_energy - 1.0) < 1e-9
    assert np.linalg.norm(H_N - H0_N) / np.linalg.norm(H0_N) < 1e-9


def test_attitude_against_dcm_kinematics_with_dop853() -> None:
    """Validation Test Description: after 200 s of torque-free tumbling the casadi/CVODES
    quaternion propagation (TIGHT) matches scipy DOP853 integrating Euler's equations with the
    direction-cosine kinematics Ċ_BN = −[ω×]C_BN to 1e-8 rad in attitude and 1e-10 rad/s in
    rate; this checks the quaternion sign convention independently."""
    params = SpacecraftParams()
    dyn = AttitudeDynamics(params, TIGHT)
    dyn.reset(0, Q0, W0, H0)
    st = dyn.update(200 * S)
    w_ref, c_ref = reference_tumble(params, 200.0)
    c = Rotation.from_quat(st.q_BN).as_matrix()
    err = Rotation.from_matrix(c @ c_ref.T).magnitude()
    assert err < 1e-8
    np.testing.assert_allclose(st.omega_BN_B, w_ref, atol=1e-10)


def test_rk4_fourth_order_convergence_against_step_halving() -> None:
    """Validation Test Description: the casadi RK4 attitude error against the TIGHT CVODES
    solution over 100 s falls by 16 ± 4 when the step halves from 1 s to 0.5 s (fourth-order
    truncation error, Hairer–Nørsett–Wanner I.3)."""
    params = SpacecraftParams()
    x0 = np.concatenate([Q0, W0 * 3, H0])
    ref = AttitudeDynamics(params, TIGHT).propagate(x0, np.zeros(3), np.zeros(3), 100.0)
    errors = []
    for step in (1.0, 0.5):
        dyn = AttitudeDynamics(params, IntegratorSettings("rk", rk_max_step_s=step))
        x = dyn.propagate(x0, np.zeros(3), np.zeros(3), 100.0)
        errors.append(np.linalg.norm(x[4:7] - ref[4:7]))
    assert 12.0 < errors[0] / errors[1] < 20.0


def test_impulse_jump_against_split_propagation() -> None:
    """Validation Test Description: an angular impulse ΔL at t = 3.7 s inside a 10 s step
    equals propagating to 3.7 s, adding Δω = I⁻¹ΔL, and propagating on (to 1e-12 rad/s);
    the wheel momentum is unchanged and the system momentum grows by dcm_NBΔL (1e-9 N m s)."""
    params = SpacecraftParams()
    dL = np.array([0.3, -0.1, 0.2])
    dyn = AttitudeDynamics(params, TIGHT)
    dyn.reset(0, Q0, W0, H0)
    H_before = inertial_momentum_N(params, Q0, W0, H0)
    st = dyn.update(10 * S, impulses=[AngularImpulse(int(3.7 * S), tuple(dL))])
    split = AttitudeDynamics(params, TIGHT)
    x = split.propagate(np.concatenate([Q0, W0, H0]), np.zeros(3), np.zeros(3), 3.7)
    dL_N = Rotation.from_quat(x[:4]).as_matrix().T @ dL
    x[4:7] += np.linalg.solve(params.inertia, dL)
    x = split.propagate(x, np.zeros(3), np.zeros(3), 6.3)
    np.testing.assert_allclose(st.omega_BN_B, x[4:7], atol=1e-12)
    np.testing.assert_allclose(st.h_B, H0, atol=0)
    H_after = inertial_momentum_N(params, st.q_BN, st.omega_BN_B, st.h_B)
    np.testing.assert_allclose(H_after - H_before, dL_N, atol=1e-9)


def test_wheel_torque_limits_and_momentum_exchange() -> None:
    """Validation Test Description: a 1 N m command is clipped to the 0.2 N m limit, so after
    20 s from rest h = 4 N m s per axis and the body spins the other way with I ω = −h
    (momentum exchange, 1e-9); a wheel near its 15 N m s limit stops at the limit exactly."""
    params = SpacecraftParams()
    dyn = AttitudeDynamics(params, TIGHT)
    dyn.reset(0)
    for k in range(1, 21):
        st = dyn.update(k * S, WheelTorqueCmd((1.0, -1.0, 1.0)))
    np.testing.assert_allclose(st.h_B, [4.0, -4.0, 4.0], atol=1e-9)
    np.testing.assert_allclose(params.inertia @ st.omega_BN_B, -np.array(st.h_B), atol=1e-9)
    dyn.reset(0, h_B=(14.9, 0.0, 0.0))
    st = dyn.update(5 * S, WheelTorqueCmd((0.2, 0.0, 0.0)))
    assert st.h_B[0] == pytest.approx(15.0, abs=1e-9)


def test_viscous_friction_decay_against_exponential() -> None:
    """Validation Test Description: with friction c_f = 0.01/s, no command and the body
    initially at rest, the wheel momentum decays as h₀ e^(−c_f t) (closed form of ḣ = −c_f h,
    since ω stays parallel to h here) to 1e-9 relative after 50 s, and the total Iω + h is
    conserved to 1e-9."""
    params = SpacecraftParams(
        inertia_kg_m2=((400.0, 0, 0), (0, 400.0, 0), (0, 0, 400.0)), wheel_friction_per_s=0.01
    )
    dyn = AttitudeDynamics(params, TIGHT)
    dyn.reset(0, h_B=(2.0, 0.0, 0.0))
    st = dyn.update(50 * S)
    assert st.h_B[0] == pytest.approx(2.0 * np.exp(-0.5), rel=1e-9)
    total = params.inertia @ st.omega_BN_B + st.h_B
    np.testing.assert_allclose(total, [2.0, 0.0, 0.0], atol=1e-9)


def test_spacecraft_params_reject_bad_inertia() -> None:
    """Validation Test Description: a non-positive-definite inertia is refused with a
    sentence quoting the matrix."""
    with pytest.raises(ValueError, match="positive definite"):
        SpacecraftParams(inertia_kg_m2=((1.0, 0, 0), (0, -1.0, 0), (0, 0, 1.0)))
