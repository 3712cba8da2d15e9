"""Tests of gnc.guidance: boresight reference, rate and acceleration feed-forward."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gnc.filter import NavEstimate
from gnc.guidance import PointingGuidance, pointing_reference
from gnc.trajectory import StraightLineFlyby

FB = StraightLineFlyby.from_sun_geometry(70.0, 1000.0, 0.0, 0.3, 0.2,
                                         v_hat_N=(0.6, 0.8, 0.0), b_hat_N=(-0.8, 0.6, 0.0))


def _dcm(t: float) -> np.ndarray:
    r, v = FB.state(t)
    return pointing_reference(r, v)[0]


@pytest.mark.parametrize("t_s", [-30.0, -5.0, 0.0, 3.0, 40.0])
def test_rate_feedforward_against_finite_difference(t_s: float) -> None:
    """Validation Test Description: ω_RN_N from guidance equals the rate extracted from a
    central finite difference of dcm_RN(t) (Ċ = −[ω_R×]C, ω_N = Cᵀ ω_R), h = 1e-3 s, to
    1e-8 rad/s; ω̇_RN_N equals the finite difference of ω to 1e-8 rad/s²."""
    h = 1e-3
    c = _dcm(t_s)
    c_dot = (_dcm(t_s + h) - _dcm(t_s - h)) / (2 * h)
    w_skew = -c_dot @ c.T
    w_R = np.array([w_skew[2, 1], w_skew[0, 2], w_skew[1, 0]])
    r, v = FB.state(t_s)
    _, w_N, dw_N = pointing_reference(r, v)
    np.testing.assert_allclose(c.T @ w_R, w_N, atol=1e-8)
    w_plus = pointing_reference(*FB.state(t_s + h))[1]
    w_minus = pointing_reference(*FB.state(t_s - h))[1]
    np.testing.assert_allclose((w_plus - w_minus) / (2 * h), dw_N, atol=1e-8)
    np.testing.assert_allclose(w_skew, -w_skew.T, atol=1e-8)  # a rotation, not a deformation


def test_boresight_and_roll_against_geometry() -> None:
    """Validation Test Description: the reference puts +z_C on the nucleus direction −r/|r|
    and +y_C along r × v (1e-12); with a camera mounted by dcm_CB the body reference is
    dcm_CBᵀ dcm_CN (1e-12)."""
    r, v = FB.state(-7.0)
    c, _, _ = pointing_reference(r, v)
    np.testing.assert_allclose(c[2], -r / np.linalg.norm(r), atol=1e-12)
    h = np.cross(r, v)
    np.testing.assert_allclose(c[1], h / np.linalg.norm(h), atol=1e-12)
    dcm_CB = Rotation.from_euler("y", 90, degrees=True).as_matrix()
    c_body, _, _ = pointing_reference(r, v, dcm_CB)
    np.testing.assert_allclose(dcm_CB @ c_body, c, atol=1e-12)


def test_latency_compensation_against_truth_at_exposure() -> None:
    """Validation Test Description: guidance from a navigation estimate 0.3 s old, asked for
    the exposure 0.2 s ahead, gives the reference computed from the true state at the
    exposure time (to 1e-12 in the quaternion): at 4°/s an uncompensated 0.5 s would be 2°."""
    t_nav, t_exp = 0, 500_000_000
    r, v = FB.state_at_ns(t_nav)
    P = tuple(tuple(float(i == j) for j in range(6)) for i in range(6))
    nav = NavEstimate(t_nav, tuple(r), tuple(v), P, 0, 0, 0, 0.0)
    ref = PointingGuidance().update(300_000_000, nav, t_exp)
    c_truth, w, _ = pointing_reference(*FB.state_at_ns(t_exp))
    q_truth = Rotation.from_matrix(c_truth).as_quat(canonical=True)
    np.testing.assert_allclose(ref.q_RN, q_truth, atol=1e-12)
    np.testing.assert_allclose(ref.omega_RN_N, w, atol=1e-15)
    assert ref.t_ns == t_exp


def test_head_on_approach_has_a_defined_reference() -> None:
    """Validation Test Description: with r ∥ v (head-on; the LOS does not turn) the
    reference still points +z_C at the nucleus (1e-12) with zero rate, instead of failing."""
    c, w, dw = pointing_reference(np.array([-1000.0, 0.0, 0.0]), np.array([10.0, 0.0, 0.0]))
    np.testing.assert_allclose(c[2], [1.0, 0.0, 0.0], atol=1e-12)
    assert np.all(w == 0) and np.all(dw == 0)
