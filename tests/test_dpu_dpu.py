"""Tests of the simulated DPU's per-frame processing on rendered Hipparcos star fields."""

import functools

import numpy as np
import pytest
from _dpu_starfield import (
    add_noise,
    load_hipparcos,
    random_quaternions,
    render_psfs,
    render_star_field,
)
from scipy.spatial.transform import Rotation

from dpu_interfaces.sim.dpu import DpuInputError, LockState, SimulatedDpu, make_processor
from renderer.scene import NAVCAM

ARCSEC = np.pi / 180 / 3600
CATALOGUE_MAG_LIMIT = 7.5  # onboard catalogue; the rendered fields go to Hp 8.0


@functools.lru_cache(maxsize=1)
def _dpu() -> SimulatedDpu:
    return make_processor(*load_hipparcos(CATALOGUE_MAG_LIMIT), gain_e_per_dn=1.0, bias_dn=100.0)


def _errors_C(q_est, q_true) -> tuple[float, float]:
    rv = (Rotation.from_quat(q_est) * Rotation.from_quat(q_true).inv()).as_rotvec()
    return float(np.hypot(rv[0], rv[1])), float(abs(rv[2]))


def test_lost_in_space_attitude_at_20_pointings_against_truth() -> None:
    """Validation Test Description: at 20 uniformly random pointings, noisy NAVCAM frames of
    the Hipparcos sky (Hp ≤ 8, projected with cv2.projectPoints) must be solved from scratch
    (lost in space) in at least 19, each with cross-boresight error ≤ 5″ and about-boresight
    error ≤ 30″ against the rendering attitude, every locked star's HIP id equal to the
    rendered star's at that position, and a covariance whose 3σ covers the error."""
    dpu = _dpu()
    rng = np.random.default_rng(20)
    solved = 0
    for k, q in enumerate(random_quaternions(20, seed=7)):
        img, xy, hip = render_star_field(q, NAVCAM, rng)
        dpu.reset()
        rep = dpu.process(k, img, k * 100_000_000)
        if not rep.q_valid:
            continue
        solved += 1
        cross, about = _errors_C(rep.q_CN, q)
        assert cross <= 5 * ARCSEC and about <= 30 * ARCSEC, (k, cross / ARCSEC, about / ARCSEC)
        assert rep.lock_state is LockState.TRACK
        for s in rep.stars:
            j = np.argmin(np.hypot(xy[:, 0] - s.x_px, xy[:, 1] - s.y_px))
            assert hip[j] == s.catalogue_id
        sig_z = np.sqrt(rep.q_cov_rad2[2][2])
        assert about <= 3 * sig_z + 1 * ARCSEC
    assert solved >= 19


def test_tracking_through_a_slew_and_losing_lock() -> None:
    """Validation Test Description: a camera slewing at 0.5°/s (50 px between frames) must be
    tracked frame to frame (TRACK, ≤ 5″ cross-boresight against the rendering attitude);
    three star-less frames must coast twice (TRACK, invalid attitude) then report LOST, and
    the next star frame must re-acquire (TRACK, valid)."""
    dpu = _dpu()
    dpu.reset()
    rng = np.random.default_rng(3)
    q0 = Rotation.from_quat(random_quaternions(1, seed=99)[0])
    omega_C = np.radians([0.5, 0.2, 0.1])
    dt_s = 0.1
    states = []
    for k in range(6):
        q = (Rotation.from_rotvec(-omega_C * k * dt_s) * q0).as_quat()
        img, _, _ = render_star_field(q, NAVCAM, rng)
        rep = dpu.process(k, img, int(k * dt_s * 1e9))
        assert rep.q_valid
        assert _errors_C(rep.q_CN, q)[0] <= 5 * ARCSEC
        states.append(rep.lock_state)
    assert states == [LockState.TRACK] * 6
    blank = add_noise(np.zeros((1024, 1024)), rng)
    lost = [dpu.process(6 + k, blank, int((6 + k) * 1e8)) for k in range(3)]
    assert [r.lock_state for r in lost] == [LockState.TRACK, LockState.TRACK, LockState.LOST]
    assert not any(r.q_valid for r in lost)
    img, _, _ = render_star_field(q0.as_quat(), NAVCAM, rng)
    rep = dpu.process(9, img, int(9e8))
    assert rep.q_valid and rep.lock_state is LockState.TRACK


def test_comet_is_reported_as_nso_not_as_star() -> None:
    """Validation Test Description: an extended blob (σ 4 px) added to a star field must be the
    first NSO, its CoB within 0.1 px of the rendered centre, with the attitude still valid
    and no locked star within 3 px of the blob."""
    dpu = _dpu()
    dpu.reset()
    rng = np.random.default_rng(8)
    q = random_quaternions(1, seed=5)[0]
    img, _, _ = render_star_field(q, NAVCAM, rng)
    blob = render_psfs(
        (1024, 1024), np.array([600.25]), np.array([410.6]), np.array([5e5]), 4.0, 16
    )
    frame = np.clip(img + add_noise(blob, rng, 0.0, 0.0), 0, 65535).astype(np.uint16)
    rep = dpu.process(0, frame, 0)
    assert rep.q_valid
    assert abs(rep.nsos[0].x_px - 600.25) < 0.1 and abs(rep.nsos[0].y_px - 410.6) < 0.1
    assert all(np.hypot(s.x_px - 600.25, s.y_px - 410.6) > 3 for s in rep.stars)


@pytest.mark.parametrize(
    ("shape", "dtype"),
    [
        ((1024, 1023), np.uint16),
        ((1024, 1024, 3), np.uint16),
        ((1024, 1024), np.int32),
        ((1024, 1024), bool),
    ],
)
def test_frame_of_wrong_shape_or_dtype_is_a_clear_error(shape, dtype) -> None:
    """Validation Test Description: a frame that is not (1024, 1024) of unsigned integers or
    floats must raise DpuInputError naming the expected and the received shape and dtype."""
    with pytest.raises(DpuInputError, match=r"expected a \(1024, 1024\) image.*got shape"):
        _dpu().process(0, np.zeros(shape, dtype=dtype), 0)


def test_futile_lost_in_space_is_rate_limited_and_reacquires() -> None:
    """Validation Test Description: frames of 12 random point sources (no sky geometry, so
    lost-in-space cannot solve) must run lost-in-space on the first 3 frames, then only on
    every 5th (DpuConfig lis_backoff_after 3, lis_backoff_every 5: 3 + 3 attempts over 18
    frames, counted by lis_attempts); the first real Hipparcos frame must be solved no later
    than 5 frames after the fakes end, against the rendering attitude within 5″; reset()
    must restore an attempt on every frame."""
    dpu = _dpu()
    dpu.reset()
    rng = np.random.default_rng(12)

    def fake() -> np.ndarray:
        x, y = rng.uniform(40, 984, 12), rng.uniform(40, 984, 12)
        return add_noise(render_psfs((1024, 1024), x, y, np.full(12, 3e4), 0.8), rng)

    for k in range(18):
        rep = dpu.process(k, fake(), k * 100_000_000)
        assert not rep.q_valid
    assert dpu.lis_attempts == 3 + 3
    q = random_quaternions(1, seed=31)[0]
    for k in range(18, 23):
        img, _, _ = render_star_field(q, NAVCAM, rng)
        rep = dpu.process(k, img, k * 100_000_000)
        if rep.q_valid:
            break
    assert rep.q_valid and _errors_C(rep.q_CN, q)[0] <= 5 * ARCSEC
    dpu.reset()
    for k in range(4):
        dpu.process(k, fake(), k * 100_000_000)
    assert dpu.lis_attempts == 3  # counted afresh: 3 attempts, the 4th frame waits its turn

