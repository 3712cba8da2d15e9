"""Tests of gnc.sensors: gyro noise, star tracker, LOS from centroids, latency."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gnc.sensors import (
    Gyro,
    GyroParams,
    LatencyLine,
    LosSensor,
    StarTracker,
    los_camera_from_centroid,
    los_measurement_from_centroid,
)

K_NAVCAM = np.array([[11730.77, 0.0, 511.5], [0.0, 11730.77, 511.5], [0.0, 0.0, 1.0]])


def test_gyro_white_noise_against_arw() -> None:
    """Validation Test Description: with the bias instability off, 0.1 s samples of a gyro
    with angle random walk N have per-axis variance N²/Δt (IEEE Std 952) to within 10 %
    (6000 samples: the sample-variance 1σ is 1.8 %), and zero mean within 5σ."""
    p = GyroParams(arw_rad_sqrt_s=1e-5, bias_instability_rad_s=0.0)
    gyro = Gyro(p, np.random.default_rng(1))
    gyro.reset(0)
    w = np.array([gyro.update(k * 100_000_000, np.zeros(3)).omega_B_rad_s
                  for k in range(1, 2001)])
    var = w.var()
    assert var == pytest.approx(1e-10 / 0.1, rel=0.1)
    assert abs(w.mean()) < 5 * math.sqrt(1e-9 / w.size)


def test_gyro_bias_against_gauss_markov() -> None:
    """Validation Test Description: with the ARW off, the bias is a first-order
    Gauss–Markov process: steady-state σ equal to the bias instability within 10 %, and
    lag-1 autocorrelation e^(−Δt/τ) = 0.905 within 0.02 (20 gyros × 1500 samples, Δt = 30 s,
    τ = 300 s)."""
    p = GyroParams(arw_rad_sqrt_s=0.0, bias_instability_rad_s=1e-6, bias_corr_time_s=300.0)
    series = []
    for seed in range(20):
        g = Gyro(p, np.random.default_rng(seed))
        g.reset(0)
        series.append([g.update(k * 30_000_000_000, np.zeros(3)).omega_B_rad_s
                       for k in range(1, 1501)])
    b = np.array(series)  # (20, 1500, 3)
    assert b.std() == pytest.approx(1e-6, rel=0.1)
    lag1 = np.mean(b[:, 1:] * b[:, :-1]) / np.mean(b * b)
    assert lag1 == pytest.approx(math.exp(-0.1), abs=0.02)


def test_centroid_to_los_against_opencv_projection() -> None:
    """Validation Test Description: points projected by cv2.projectPoints (no distortion)
    come back as unit rays parallel to the points' camera-frame directions to 1e-12 rad."""
    pts_C = np.array([[0.01, -0.02, 1.0], [-0.03, 0.01, 2.0], [0.0, 0.0, 5.0]])
    px, _ = cv2.projectPoints(pts_C, np.zeros(3), np.zeros(3), K_NAVCAM, np.zeros(5))
    for p, (x, y) in zip(pts_C, px[:, 0, :], strict=True):
        u = los_camera_from_centroid(float(x), float(y), K_NAVCAM)
        assert np.linalg.norm(np.cross(u, p / np.linalg.norm(p))) < 1e-12


def test_los_measurement_in_inertial_frame() -> None:
    """Validation Test Description: a centroid of a nucleus seen from a camera at attitude
    q_CN gives u_N = dcm_CNᵀ u_C along the true spacecraft → nucleus direction (1e-12), with
    σ = σ_px / f."""
    q_CN = Rotation.from_euler("zyx", [20, -35, 60], degrees=True).as_quat()
    r_N = np.array([-800.0, 300.0, 120.0])  # spacecraft relative to the nucleus
    u_C = Rotation.from_quat(q_CN).as_matrix() @ (-r_N / np.linalg.norm(r_N))
    (x, y), = cv2.projectPoints(u_C[None], np.zeros(3), np.zeros(3), K_NAVCAM, None)[0][:, 0]
    m = los_measurement_from_centroid(5, float(x), float(y), K_NAVCAM, q_CN, sigma_px=0.5)
    np.testing.assert_allclose(m.u_N, -r_N / np.linalg.norm(r_N), atol=1e-12)
    assert m.sigma_rad == pytest.approx(0.5 / 11730.77)


def test_latency_line_and_star_tracker_validity() -> None:
    """Validation Test Description: a 100 ms delay line releases each message exactly when
    its latency has elapsed and in order; the star tracker's solution is invalid above its
    1°/s rate limit, valid below, and its error has σ ≈ 2e-5 rad per axis (within 10 %)."""
    line: LatencyLine[int] = LatencyLine(100_000_000)
    line.push(0, 1)
    line.push(50_000_000, 2)
    assert line.pop_ready(99_999_999) == []
    assert line.pop_ready(100_000_000) == [1]
    assert line.pop_ready(150_000_000) == [2]
    st = StarTracker(latency_ns=0, rng=np.random.default_rng(0))
    st.reset(0)
    q = Rotation.from_euler("x", 10, degrees=True).as_quat()
    assert not st.update(1, q, [0.0, 0.03, 0.0])[0].valid
    errs = []
    for k in range(2000):
        m = st.update(k + 2, q, [0.0, 0.01, 0.0])[0]
        assert m.valid
        errs.append((Rotation.from_quat(m.q_BN) * Rotation.from_quat(q).inv()).as_rotvec())
    assert np.std(errs) == pytest.approx(2e-5, rel=0.1)


def test_los_sensor_field_of_view_and_latency() -> None:
    """Validation Test Description: the simulated tracker reports the nucleus valid inside
    the 2.5° half field and invalid at 3° off-axis, delivered one latency (100 ms) after the
    exposure with the exposure time stamped."""
    sensor = LosSensor(sigma_rad=0.0, latency_ns=100_000_000)
    sensor.reset(0)
    q_id = np.array([0.0, 0.0, 0.0, 1.0])
    r_on = np.array([0.0, 0.0, -1000.0])  # nucleus on +z_B = boresight
    off = math.radians(3.0)
    r_off = -1000.0 * np.array([math.sin(off), 0.0, math.cos(off)])
    assert sensor.update(0, r_on, q_id, q_id) == []
    got = sensor.update(100_000_000, r_off, q_id, q_id)
    assert len(got) == 1 and got[0].valid and got[0].t_ns == 0
    got = sensor.update(200_000_000, r_off, q_id, q_id)
    assert got[0].t_ns == 100_000_000 and not got[0].valid
