"""Stability suite — dynamics and filter: the hard cases of issue 9 run from the GNC tests'
own helpers and case lists (not copied), plus one long integration that lives only here.

- dynamics: the 5°/s kick 5 s before closest approach at 70 km/s
  (tests/test_gnc_kinematic_loop.py, its parametrised kick list); torque-free invariants
  over 1000 s (tests/test_gnc_dynamics.py); a 5°/s tumble integrated for 10⁴ s against
  scipy DOP853 (below);
- filter: closest approach at 70 km/s (tests/test_gnc_filter.py's χ² NEES Monte Carlo at
  70 km/s), 10⁴ km initial uncertainty, a LOS measurement at the pole of a
  right-ascension/declination parametrisation, 10 km from the nucleus.

Each delegated test asserts finiteness (SPD covariances, unit quaternions) and its own
tolerance against an independent reference (χ² bounds, rotated problem, DOP853).
"""

from __future__ import annotations

import numpy as np
from scipy.integrate import solve_ivp
from scipy.spatial.transform import Rotation
from test_gnc_dynamics import test_torque_free_conservation_against_invariants as _invariants
from test_gnc_filter import test_camera_10_km_from_nucleus_stays_stable as _ten_km
from test_gnc_filter import test_filter_started_with_1e4_km_uncertainty_converges as _wide_p0
from test_gnc_filter import test_measurement_at_the_pole_against_rotated_problem as _pole
from test_gnc_filter import test_nees_against_chi_square_bounds as _nees
from test_gnc_kinematic_loop import test_kicks_near_ca_stay_numerically_stable as _kick

from gnc.dynamics import TIGHT, AttitudeDynamics, SpacecraftParams
from gnc.frames import skew

_S = 1_000_000_000
_DEG = np.pi / 180


def test_dynamics_5_deg_s_kick_near_closest_approach() -> None:
    """Validation Test Description: tests/test_gnc_kinematic_loop.py's kick case at 5°/s
    (its own assertions: finite, unit quaternion, inertial momentum conserved)."""
    _kick(5.0)


def test_dynamics_torque_free_invariants_over_1000_s() -> None:
    """Validation Test Description: tests/test_gnc_dynamics.py's invariant case (energy and
    inertial momentum to 1e-9 relative, |q| to 1e-12, over 1000 s)."""
    _invariants()


def test_dynamics_long_5_deg_s_tumble_against_dop853() -> None:
    """Validation Test Description: a 5°/s tumble about an axis off the principal axes,
    torque-free, integrated by the casadi/CVODES dynamics (TIGHT) for 10⁴ s in 100 s steps:
    |q| within 1e-12 of 1 at every step, all finite, and the final attitude within 1e-6 rad
    and rate within 1e-9 rad/s of scipy DOP853 (rtol 1e-13) integrating Euler's equations
    with the DCM kinematics Ċ = −[ω×]C (independent of the quaternion form)."""
    params = SpacecraftParams()
    w0 = 5 * _DEG * np.array([0.6, 0.0, 0.8])
    q0 = Rotation.from_euler("xyz", [5, 10, -15], degrees=True).as_quat()
    dyn = AttitudeDynamics(params, TIGHT)
    st = dyn.reset(0, q0, w0, np.zeros(3))
    for k in range(1, 101):
        st = dyn.update(k * 100 * _S)
        assert np.all(np.isfinite(st.q_BN)) and np.all(np.isfinite(st.omega_BN_B))
        assert abs(np.linalg.norm(st.q_BN) - 1.0) < 1e-12
    inertia = params.inertia

    def f(_t: float, y: np.ndarray) -> np.ndarray:
        w, c = y[:3], y[3:].reshape(3, 3)
        return np.concatenate(
            [np.linalg.solve(inertia, -np.cross(w, inertia @ w)), (-skew(w) @ c).ravel()]
        )

    y0 = np.concatenate([w0, Rotation.from_quat(q0).as_matrix().ravel()])
    sol = solve_ivp(f, (0.0, 1e4), y0, method="DOP853", rtol=1e-13, atol=1e-14)
    c_ref = sol.y[3:, -1].reshape(3, 3)
    err = Rotation.from_matrix(Rotation.from_quat(st.q_BN).as_matrix() @ c_ref.T).magnitude()
    assert err < 1e-6
    np.testing.assert_allclose(st.omega_BN_B, sol.y[:3, -1], atol=1e-9)


def test_filter_closest_approach_at_70_km_s() -> None:
    """Validation Test Description: tests/test_gnc_filter.py's NEES Monte Carlo at 70 km/s
    (100 runs through closest approach; NEES inside its 95 % χ² bounds, covariance SPD and
    symmetric to 1e-12)."""
    _nees(70.0)


def test_filter_1e4_km_initial_uncertainty() -> None:
    """Validation Test Description: tests/test_gnc_filter.py's 10⁴ km (1σ) start (finite,
    SPD, final errors within 4σ and below 1000 km)."""
    _wide_p0()


def test_filter_measurement_at_the_pole() -> None:
    """Validation Test Description: tests/test_gnc_filter.py's pole case (the update along
    +z_N equals the rotated generic problem to 1e-9)."""
    _pole()


def test_filter_10_km_from_the_nucleus() -> None:
    """Validation Test Description: tests/test_gnc_filter.py's 10 km miss (SPD, NEES below
    its 99.9 % χ² bound, final errors within 4σ)."""
    _ten_km()
