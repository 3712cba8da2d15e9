"""Validates the pure parts of running several cameras: mounting, field of view, the loop's
tick, aperture hits and scripted failures (harness.orchestrator.cameras), the fusion
additions of gnc.filter (FusedNavFilter, AttitudeEstimator), and one camera's statistics
(harness.metrics.camera_metrics).

References: scipy's Rotation (mounting rolls, attitude propagation at a constant rate: the
closed form exp(−[ω×]t)), the pinhole field of view 2·atan(w·p/2f), the plain NavFilter fed
the same measurements in time order (the fused filter's fixed-lag replay must equal it), and
the geometry of a disc (aperture hits), and for the statistics a table built with known
errors (the median and percentile as numpy defines them, the nucleus's angular radius R/r).
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gnc.filter import (
    AttitudeEstimator,
    AttitudeMeasurement,
    FusedNavFilter,
    LosMeasurement,
    NavFilter,
)
from harness.metrics import camera_metrics
from harness.orchestrator.cameras import (
    aperture_hit,
    base_tick_ns,
    failure_at,
    mounting_dcm_CB,
    with_fov,
)
from harness.scenario import Aperture, CameraFailure
from renderer.scene import NAVCAM

_NS = 1_000_000_000


def test_mounting_against_scipy_rotations() -> None:
    """Validation Test Description: +z_B with no roll is the identity; any boresight gives an
    orthonormal dcm_CB (det +1, 1e-12) whose third row is the boresight; a roll φ equals
    scipy's rotation of the C axes about the boresight by φ (1e-12)."""
    np.testing.assert_allclose(mounting_dcm_CB(), np.eye(3), atol=1e-15)
    b = np.array([0.0, 0.866, -0.5]) / np.linalg.norm([0.0, 0.866, -0.5])
    M0 = mounting_dcm_CB(b, 0.0)
    np.testing.assert_allclose(M0 @ M0.T, np.eye(3), atol=1e-12)
    assert abs(np.linalg.det(M0) - 1.0) < 1e-12
    np.testing.assert_allclose(M0[2], b, atol=1e-12)
    phi = math.radians(37.0)
    M = mounting_dcm_CB(b, phi)
    # rolling the camera by φ about +z_C: C' = Rz(φ)ᵀ C in row form
    expected = Rotation.from_rotvec([0.0, 0.0, phi]).as_matrix().T @ M0
    np.testing.assert_allclose(M, expected, atol=1e-12)
    with pytest.raises(ValueError, match="orthonormal"):
        mounting_dcm_CB(dcm_CB=np.diag([1.0, 1.0, 2.0]))


def test_field_of_view_against_the_pinhole_formula() -> None:
    """Validation Test Description: with_fov(NAVCAM, 30°) has a field 2·atan(w·p/2f) of 30°
    (1e-12 rad) with the pixel grid unchanged."""
    cam = with_fov(NAVCAM, 30.0)
    assert cam.width_px == NAVCAM.width_px
    assert abs(cam.fov_x_rad - math.radians(30.0)) < 1e-12


def test_base_tick_is_the_gcd_and_incommensurate_rates_are_refused() -> None:
    """Validation Test Description: 10 Hz and 4 Hz tick at 50 ms (math.gcd of 100 and 250
    ms); 10 Hz and 3 Hz (no common divisor ≥ 1 ms) are refused with a sentence."""
    assert base_tick_ns([100_000_000, 250_000_000]) == 50_000_000
    assert base_tick_ns([100_000_000]) == 100_000_000
    with pytest.raises(ValueError, match="at least 1 ms"):
        base_tick_ns([100_000_000, round(_NS / 3)])


def test_aperture_hit_and_scripted_failures() -> None:
    """Validation Test Description: a point on the shield 3 cm from a 4 cm aperture's centre
    hits it, 5 cm does not; a scripted camera failure holds from t_s until until_s
    (exclusive), a link failure is reported as such, and a camera failure wins over it."""
    ap = Aperture(centre_B_m=(-1.0, 0.3, 0.2), radius_m=0.04)
    assert aperture_hit((-1.0, 0.33, 0.2), ap)
    assert not aperture_hit((-1.0, 0.35, 0.2), ap)
    assert not aperture_hit((-1.0, 0.3, 0.2), None)
    f = (CameraFailure(t_s=-30.0, until_s=-28.0), CameraFailure(t_s=-29.0, what="link"))
    assert failure_at(f, -30.5) is None
    assert failure_at(f, -30.0) == "camera"
    assert failure_at(f, -28.5) == "camera"
    assert failure_at(f, -28.0) == "link"


def _flyby(t_s: float) -> tuple[np.ndarray, np.ndarray]:
    v = np.array([70.0, 0.0, 0.0])
    return np.array([0.0, 1000.0, 0.0]) + t_s * v, v


def test_fused_filter_equals_the_in_order_filter_under_latency() -> None:
    """Validation Test Description: two LOS sources (latencies 50 and 180 ms, σ 1e-4 and
    5e-4 rad) whose measurements reach the fused filter out of time order give, at every tick
    after the horizon, the same estimate as gnc.filter.NavFilter fed the same measurements in
    time order (1e-9 km), and every measurement is counted once under its source."""
    rng = np.random.default_rng(4)
    ticks = np.arange(0, 61) * 50_000_000 - 30 * _NS
    sources = {"nav": (50_000_000, 1e-4, 100_000_000), "wac": (180_000_000, 5e-4, 50_000_000)}
    meas: list[tuple[int, LosMeasurement]] = []  # (arrival, measurement)
    for name, (lat, sig, period) in sources.items():
        for t in ticks[:: period // 50_000_000]:
            r, _ = _flyby(t / _NS)
            u = -r / np.linalg.norm(r) + sig * rng.normal(size=3)
            m = LosMeasurement(int(t), tuple(u / np.linalg.norm(u)), sig, True, name)
            meas.append((int(t) + lat, m))
    r0, v0 = _flyby(ticks[0] / _NS)
    P0 = np.diag([25.0] * 3 + [1e-4] * 3)
    x0 = r0 + np.array([3.0, -2.0, 1.0])
    fused = FusedNavFilter(horizon_ns=180_000_000)
    fused.reset(int(ticks[0]), x0, v0, P0)
    horizon = 180_000_000
    for t in ticks:
        arrived = [m for a, m in meas if ticks[0] <= a <= t and a > t - 50_000_000]
        est = fused.update(int(t), arrived)
        ref = NavFilter()
        ref.reset(int(ticks[0]), x0, v0, P0)
        done = sorted((m for a, m in meas if a <= t), key=lambda m: (m.t_ns, m.source))
        for m in done:
            ref.update(m.t_ns, m)
        ref_est = ref.update(int(t))
        if t >= ticks[0] + horizon:
            np.testing.assert_allclose(est.r_BN_N_km, ref_est.r_BN_N_km, atol=1e-9)
    total = sum(c.accepted + c.rejected for c in fused.counts.values())
    committed = sum(1 for a, m in meas if m.t_ns <= ticks[-1] - horizon and a <= ticks[-1])
    assert total == committed
    assert set(fused.counts) == {"nav", "wac"}


def test_fused_filter_gates_an_outlier_per_source() -> None:
    """Validation Test Description: a LOS 0.05 rad off (a star taken for the nucleus) from
    one source is rejected by the χ²(2) gate and counted under that source, not the other."""
    r0, v0 = _flyby(-30.0)
    f = FusedNavFilter(horizon_ns=0)
    f.reset(-30 * _NS, r0, v0, np.diag([1.0] * 3 + [1e-6] * 3))
    u = -r0 / np.linalg.norm(r0)
    bad = Rotation.from_rotvec([0.0, 0.0, 0.05]).apply(u)
    t = -30 * _NS + 100_000_000
    good = -_flyby(t / _NS)[0]
    f.update(t, [LosMeasurement(t, tuple(bad), 1e-4, True, "wac"),
                 LosMeasurement(t, tuple(good / np.linalg.norm(good)), 1e-4, True, "nav")])
    assert f.counts["wac"].rejected == 1 and f.counts["wac"].accepted == 0
    assert f.counts["nav"].accepted == 1 and f.counts["nav"].rejected == 0


def test_attitude_estimator_against_constant_rate_closed_form() -> None:
    """Validation Test Description: propagated with a constant body rate ω for 2 s in 50 ms
    steps, dcm_BN equals exp(−[ω×]t)·dcm_BN(0) (scipy from_rotvec, 1e-12 rad); a star
    tracker solution exposed 0.3 s earlier is carried to now by the gyro (the estimate then
    equals the truth to 1e-12 rad); two trackers of σ 1″ and 3″ average with weights 1/σ²
    (scipy Rotation.mean, 1e-9 rad); a solution 0.1 rad off is rejected and counted."""
    q0 = Rotation.from_rotvec([0.1, -0.2, 0.3])
    w = np.array([0.01, -0.02, 0.015])
    est = AttitudeEstimator()
    est.reset(0, q0.as_quat())
    truth = {0: q0}
    for k in range(1, 41):
        t = k * 50_000_000
        est.propagate(t, w)
        truth[t] = Rotation.from_rotvec(-w * t / _NS) * q0
    now = 40 * 50_000_000
    err = (Rotation.from_quat(est.q_BN_at()) * truth[now].inv()).magnitude()
    assert err < 1e-12
    # a biased estimate, reset by a solution exposed 0.3 s ago
    t_m = now - 300_000_000
    est2 = AttitudeEstimator()
    est2.reset(0, (Rotation.from_rotvec([1e-4, 0, 0]) * q0).as_quat())
    for k in range(1, 41):
        est2.propagate(k * 50_000_000, w)
    est2.update(now, [AttitudeMeasurement(t_m, tuple(truth[t_m].as_quat()), 1e-5, "st")])
    assert (Rotation.from_quat(est2.q_BN_at()) * truth[now].inv()).magnitude() < 1e-12
    arc = math.radians(1.0 / 3600.0)
    a = Rotation.from_rotvec([2e-5, 0, 0]) * truth[now]
    b = Rotation.from_rotvec([0, 2e-5, 0]) * truth[now]
    est2.update(now, [AttitudeMeasurement(now, tuple(a.as_quat()), arc, "st1"),
                      AttitudeMeasurement(now, tuple(b.as_quat()), 3 * arc, "st2")])
    ref = Rotation.from_quat(np.stack([a.as_quat(), b.as_quat()])).mean(weights=[1.0, 1 / 9])
    assert (Rotation.from_quat(est2.q_BN_at()) * ref.inv()).magnitude() < 1e-9
    off = Rotation.from_rotvec([0.1, 0, 0]) * truth[now]
    est2.update(now, [AttitudeMeasurement(now, tuple(off.as_quat()), arc, "st1")])
    assert est2.n_rejected == {"st1": 1}
    assert (Rotation.from_quat(est2.q_BN_at()) * ref.inv()).magnitude() < 1e-9


def test_camera_metrics_inside_the_nucleus_and_a_robust_attitude_error() -> None:
    """Validation Test Description: ten NAVCAM frames from 4000 km down to 1000 km whose CoB
    error is 0.5·R/r on eight frames and 1.5·R/r on two (R = 1.62 km, the 67P-like
    equal-volume radius) give cob_inside_nucleus_fraction 0.8 exactly; of ten DPU attitude
    solutions nine are 10″ off and one is a false identification 100° off: the median is
    10″ and the 90th percentile (numpy's linear interpolation) 10″ + 0.1·(360000″ − 10″),
    while the RMS is √(0.1)·360000″ to 0.01 %; the LOS error near closest approach covers
    only the frames below twice the minimum range."""
    n, R = 10, 1.62
    rng = np.linspace(4000.0, 1000.0, n)
    k = np.where(np.arange(n) < 8, 0.5, 1.5)
    err = k * R / rng
    arc = math.radians(1.0 / 3600.0)
    att = np.full(n, 10.0 * arc)
    att[3] = math.radians(100.0)
    los = np.where(rng < 2000.0, 2e-4, 1e-4)
    cam = {
        "t_s": np.arange(n) * 0.1,
        "failed": np.array([""] * n, dtype=object),
        "cob_alpha_rad": err * 0.6,
        "cob_beta_rad": err * 0.8,
        "range_km": rng,
        "los_err_rad": los,
        "dpu_att_err_rad": att,
        "lock_state": np.array(["NSO_LOCKED"] * n, dtype=object),
        "q_dpu_valid": np.ones(n),
    }
    m = camera_metrics(cam, "nav", nucleus_radius_km=R)
    assert m["nav.cob_inside_nucleus_fraction"] == 0.8
    assert m["nav.dpu_attitude_solutions"] == 10
    assert m["nav.dpu_attitude_error_median_arcsec"] == pytest.approx(10.0, rel=1e-12)
    assert m["nav.dpu_attitude_error_p90_arcsec"] == pytest.approx(10.0 + 0.1 * (360000.0 - 10.0),
                                                                  rel=1e-12)
    assert m["nav.dpu_attitude_error_rms_arcsec"] == pytest.approx(math.sqrt(0.1) * 360000.0,
                                                                  rel=1e-4)
    assert m["nav.los_error_close_urad"] == pytest.approx(200.0, rel=1e-12)
    assert m["nav.los_error_rms_urad"] > 100.0
    assert "nav.cob_inside_nucleus_fraction" not in camera_metrics(cam, "nav")
