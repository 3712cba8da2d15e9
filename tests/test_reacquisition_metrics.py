"""Tests of the kick metrics against a control run, the LOS uncertainty that sizes the search,
and the reacquisition mode logic."""

import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from gnc.control import Mode, PointingModeManager
from gnc.guidance import los_sigma_rad
from harness.campaigns.reacquisition import control_overrides, grain_impulse_Nms
from harness.metrics import kick_response

DEG = math.pi / 180.0
NS = 1_000_000_000


def _table(t, pitch_deg, locked, fired=None):
    """Loop-telemetry columns of a body pitched ``pitch_deg`` about y at each tick."""
    q = Rotation.from_rotvec(np.outer(np.radians(pitch_deg), [0.0, 1.0, 0.0])).as_quat()
    return {
        "t_s": np.asarray(t, dtype=np.float64),
        "q_BN_x": q[:, 0], "q_BN_y": q[:, 1], "q_BN_z": q[:, 2], "q_BN_w": q[:, 3],
        "lock_state": np.where(locked, "NSO_LOCKED", "COMA_ONLY").astype(object),
        "cam_fired": np.ones(len(t)) if fired is None else np.asarray(fired, np.float64),
        "boresight_error_rad": np.radians(np.abs(pitch_deg) + 0.01),
    }


def test_kick_response_against_a_hand_built_pair() -> None:
    """Validation Test Description: a kicked run at 5 Hz whose attitude departs from the
    control's at the kick (t = 1 s) by 3° and returns linearly to 0 at t = 5 s, without a
    nucleus lock from 1.6 s to 2.8 s (7 frames) while the control keeps it throughout: the
    response has lock_lost_s = 7 × 0.2 s, reacquisition at the first tick within 0.05° that
    starts 1 s of lock and agreement (t = 5.0 s − 1 s = 4.0 s), peak offset 3°, and peak
    boresight error 3.01°; with a 3 s limit it is not reacquired."""
    t = np.round(np.arange(0.0, 10.0, 0.2), 10)
    off = np.where(t <= 1.0, 0.0, np.clip(3.0 * (5.0 - t) / 4.0, 0.0, None))
    off[t > 1.0] = np.minimum(off[t > 1.0], 3.0)
    lock_k = ~((t >= 1.6 - 1e-9) & (t <= 2.8 + 1e-9))
    kicked = _table(t, off, lock_k)
    control = _table(t, np.zeros_like(t), np.ones_like(t, bool))
    r = kick_response(kicked, control, 1.0, 0.05 * DEG, hold_s=1.0)
    assert r.lock_lost_s == pytest.approx(7 * 0.2)
    assert r.reacquisition_time_s == pytest.approx(4.0)
    assert r.peak_pointing_offset_deg == pytest.approx(3.0 * (5.0 - 1.2) / 4.0, abs=1e-9)
    assert r.peak_boresight_error_deg == pytest.approx(r.peak_pointing_offset_deg + 0.01)
    assert r.reacquired
    assert not kick_response(kicked, control, 1.0, 0.05 * DEG, 1.0, limit_s=3.0).reacquired


def test_kick_response_never_reacquired_and_mismatched_grids() -> None:
    """Validation Test Description: a kicked run that never re-locks after the kick has no
    reacquisition time (NaN) and is not reacquired, although its attitude matches the
    control's; frames the control had not locked either do not count as lost; two runs on
    different time grids are refused with both grids named."""
    t = np.round(np.arange(0.0, 6.0, 0.2), 10)
    kicked = _table(t, np.zeros_like(t), t <= 1.0)
    control = _table(t, np.zeros_like(t), t <= 3.0)
    r = kick_response(kicked, control, 1.0)
    assert math.isnan(r.reacquisition_time_s) and not r.reacquired
    assert r.lock_lost_s == pytest.approx(10 * 0.2)  # 1.2 … 3.0 s
    with pytest.raises(ValueError, match="one time grid"):
        kick_response(kicked, _table(t[:-1], np.zeros(t.size - 1), t[:-1] < 9), 1.0)


def test_los_sigma_against_monte_carlo_directions() -> None:
    """Validation Test Description: the 1σ angular uncertainty of −r/|r| from a position
    covariance (50 km along one cross-LOS axis, 10 km along the other, 20 km along the LOS
    at 1000 km) equals, to 3 %, the standard deviation of the sampled directions' angle
    along the larger axis (10⁵ samples): 0.05 rad; the attitude σ adds in quadrature."""
    r = np.array([0.0, -1000.0, 0.0])
    P = np.diag([50.0**2, 20.0**2, 10.0**2])
    rng = np.random.default_rng(1)
    s = r + rng.multivariate_normal(np.zeros(3), P, size=100_000)
    ang_x = np.arctan2(-s[:, 0], -s[:, 1])  # the direction's angle about z (the 50 km axis)
    assert los_sigma_rad(r, P) == pytest.approx(float(np.std(ang_x)), rel=0.03)
    assert los_sigma_rad(r, P, 0.05) == pytest.approx(math.hypot(0.05, 0.05), rel=1e-9)


def test_search_pattern_sized_by_covariance_and_events() -> None:
    """Validation Test Description: a lost lock with the predicted direction known to 0.1°
    (3σ = 0.3° inside the 1.5° stare radius) stares at the prediction (zero offsets, radius
    0); known to 2° it spirals out to 3σ = 6° and no further, restarting from the centre;
    each mode change is one transition, in order lock_lost → reacquiring → relocked, with the
    time without lock on the last."""
    dt = NS // 5
    for sigma_deg, radius_deg in ((0.1, 0.0), (2.0, 6.0)):
        m = PointingModeManager()
        m.reset(0)
        m.update(0, True)
        rho = []
        for k in range(1, 600):
            st = m.update(k * dt, False, 0.0, sigma_deg * DEG)
            rho.append(math.hypot(*st.offset_C_rad))
        assert st.mode is Mode.SEARCH
        assert st.search_radius_rad == pytest.approx(radius_deg * DEG)
        assert max(rho) <= radius_deg * DEG + 1e-12
        if radius_deg:
            assert max(rho) > 0.9 * radius_deg * DEG and min(rho[50:]) < 0.5 * DEG
    events = [e.event for e in m.pop_transitions()]
    assert events == ["lock_lost"]
    for k in range(600, 604):
        m.update(k * dt, True, 0.0, 0.1 * DEG)
    tr = m.pop_transitions()
    assert [e.event for e in tr] == ["reacquiring", "relocked"]
    assert tr[-1].detail["lost_s"] == pytest.approx(602 * 0.2 - 0.0)


def test_handover_while_another_camera_tracks() -> None:
    """Validation Test Description: the guiding camera loses the nucleus while a wide-angle
    camera still delivers it: HANDOVER (no search offsets); when the wide camera loses it too,
    SEARCH; the guiding camera's LOS back → REACQUIRE → TRACK."""
    dt = NS // 5
    m = PointingModeManager()
    m.reset(0)
    m.update(0, True)
    modes = []
    for k in range(1, 30):
        other = k < 15
        st = m.update(k * dt, False, 0.0, 0.01 * DEG, other_valid=other)
        modes.append(st.mode)
        assert st.offset_C_rad == (0.0, 0.0)
    assert Mode.HANDOVER in modes and modes[-1] is Mode.SEARCH
    for k in range(30, 34):
        st = m.update(k * dt, True, 0.0, 0.01 * DEG)
    assert st.mode is Mode.TRACK
    assert [e.event for e in m.pop_transitions()] == [
        "handover", "search", "reacquiring", "relocked"
    ]


def test_control_overrides_and_grain_impulse() -> None:
    """Validation Test Description: the control run keeps every override but the kick's
    (and sets no kicks); a 50 mg grain at 70 km/s on a 0.77 m lever arm gives 2.695 N m s
    (β m v ℓ, DESIGN.md §7)."""
    ov = {"dust.kicks[0].dL_Nms": [0, 1, 0], "dust.kicks[0].t_s": 0.0, "time.t_end_s": 9.0}
    assert control_overrides(ov) == {"time.t_end_s": 9.0, "dust.kicks": []}
    assert grain_impulse_Nms(50e-6, 70.0, 0.77) == pytest.approx(2.695)


def test_campaign_summary_groups_and_table() -> None:
    """Validation Test Description: the campaign summary groups runs by (axis, size, time):
    two seeds of one kick, one reacquired in 4 s and one re-locked only after 40 s (beyond the
    limit), give a success rate of 0.5 and a mean reacquisition time of 22 s; a kick never
    re-locked shows "never" in the Markdown table."""
    from harness.campaigns.reacquisition import markdown_table, summarise

    base = {"axis": "y", "kick_dL_Nms": 5.0, "kick_t_s": 0.0, "kick_rate_deg_s": 0.64,
            "lock_lost_s": 1.0, "peak_boresight_error_deg": 1.0}
    rows = [
        {**base, "reacquisition_time_s": 4.0, "reacquired": 1.0},
        {**base, "reacquisition_time_s": 40.0, "reacquired": 0.0},
        {**base, "kick_dL_Nms": 15.0, "reacquisition_time_s": math.nan, "reacquired": 0.0},
    ]
    s = summarise(rows)
    assert [(x["kick_dL_Nms"], x["runs"], x["success_rate"]) for x in s] == [
        (5.0, 2, 0.5), (15.0, 1, 0.0)
    ]
    assert s[0]["reacquisition_time_s"] == pytest.approx(22.0)
    assert "| never |" in markdown_table(s) and "| 22.0 |" in markdown_table(s)
