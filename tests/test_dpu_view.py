"""Tests of what the DPU says it sees: nucleus, coma only at the field's edge, or nothing,
and the nucleus tracker's modes (search, acquisition, track, lost) on the wire."""

import math

import numpy as np
import pytest
from _dpu_starfield import add_noise, load_hipparcos

from dpu_interfaces.protocol import LockState
from dpu_interfaces.protocol.messages import NUCLEUS_LOCKS
from dpu_interfaces.sim.dpu import DpuConfig, NsoMode, SimulatedDpu, TargetView
from dpu_interfaces.sim.lock import NsoTracker
from dpu_interfaces.sim.nso import classify_view, detect_nsos
from dpu_interfaces.sim.pipeline import report_to_telemetry
from dpu_interfaces.sim.roi import Roi
from dpu_interfaces.sim.star_id import StarCatalogue
from renderer.scene import NAVCAM

CAM = NAVCAM.with_size(128, 128)  # the reacquisition scenario's NAVCAM: 5° over 128 px
DEG_PX = math.radians(1.0) / CAM.ifov_rad  # ≈ 25.6 px per degree


def coma_frame(
    off_deg: float, nucleus: bool, rng: np.random.Generator, amp_e: float = 3e5,
    nucleus_e: float = 1e5,
) -> np.ndarray:
    """A 128² frame [DN] of a 1/ρ coma (sunward-brightened 1 + 0.3 cos φ) whose centre is
    ``off_deg`` right of the boresight, and a 3 px-radius nucleus disc there if ``nucleus``,
    with shot and read noise, unsaturated (16-bit ADC) so that the peak is a point
    (independent of the DPU: the truth is the centre's position)."""
    cx, cy = 63.5 + off_deg * DEG_PX, 60.0
    y, x = np.mgrid[0:128, 0:128].astype(np.float64)
    rho = np.maximum(np.hypot(x - cx, y - cy), 0.5)
    img = amp_e * (1.0 + 0.3 * np.cos(np.arctan2(y - cy, x - cx) - 0.5)) / rho
    if nucleus:
        img += nucleus_e * (rho <= 3.0)
    return add_noise(img, rng, read_noise_e=10.0, bias_dn=50.0, gain_e_per_dn=25.0, adc_bits=16)


def _dpu() -> SimulatedDpu:
    # no stars in these frames: a token onboard catalogue is enough (no attitude, q invalid)
    return SimulatedDpu(StarCatalogue(*load_hipparcos(5.0)), DpuConfig(intrinsics=CAM,
                                                                   gain_e_per_dn=25.0))


@pytest.mark.parametrize(
    ("off_deg", "view", "wire"),
    [(2.8, TargetView.COMA_EDGE, LockState.COMA_ONLY),
     (3.7, TargetView.COMA_EDGE, LockState.COMA_ONLY),
     (6.0, TargetView.NONE, LockState.NO_LOCK)],
)
def test_coma_only_view_against_nucleus_outside_the_field(
    off_deg: float, view: TargetView, wire: LockState
) -> None:
    """Validation Test Description: the nucleus 2.8° or 3.7° (an 8 N m s kick at CA) off
    the boresight — outside the 5° field's 2.5° half-width — with its coma in the field: the
    brightest component runs off the right edge (its peak within 2 px of the border), so the
    view is COMA_EDGE, the nucleus tracker never leaves SEARCH over 10 frames, and every
    frame's wire lock state is COMA_ONLY, which is not a nucleus lock. At 6° the coma left
    in the field is too flat to rise 5σ above its border: nothing (NO_LOCK). (Before the
    view check, frames like the first two were NSO_LOCKED with the coma's CoB as nucleus.)"""
    rng = np.random.default_rng(24)
    dpu = _dpu()
    for k in range(10):
        rep = dpu.process(k, coma_frame(off_deg, nucleus=True, rng=rng), k * 200_000_000)
        assert rep.view is view
        assert rep.nso_mode is NsoMode.SEARCH
        if view is TargetView.COMA_EDGE:
            assert rep.nsos[0].touches_border and rep.nsos[0].peak_x_px >= 125.0
        tm = report_to_telemetry(rep)
        assert tm.lock_state is wire and tm.lock_state not in NUCLEUS_LOCKS


@pytest.mark.parametrize("off_deg", [0.0, 1.5, 2.2])
def test_nucleus_view_against_nucleus_inside_the_field(off_deg: float) -> None:
    """Validation Test Description: the same coma with the nucleus 0°, 1.5° or 2.2° off the
    boresight (inside the half-field; at 2.2° it is 7 px from the edge and the coma blob
    touches the border): the view is NUCLEUS with the component's peak within 1.5 px of the
    nucleus centre; the tracker goes SEARCH → ACQUISITION (first frame, NSO_ACQUIRING) →
    TRACK (second, NSO_LOCKED) and stays there."""
    rng = np.random.default_rng(7)
    dpu = _dpu()
    states = []
    for k in range(4):
        rep = dpu.process(k, coma_frame(off_deg, nucleus=True, rng=rng), k * 200_000_000)
        assert rep.view is TargetView.NUCLEUS
        assert abs(rep.nsos[0].peak_x_px - (63.5 + off_deg * DEG_PX)) <= 1.5
        assert abs(rep.nsos[0].peak_y_px - 60.0) <= 1.5
        states.append(report_to_telemetry(rep).lock_state)
    assert states == [LockState.NSO_ACQUIRING] + [LockState.NSO_LOCKED] * 3


def test_lost_then_search_then_reacquired_on_the_wire() -> None:
    """Validation Test Description: tracked nucleus (2 frames), then 6 frames of coma only
    (nucleus 3.7° off), then the nucleus back: the wire shows NSO_ACQUIRING, NSO_LOCKED,
    COMA_ONLY ×6 (the view wins over the coasting LOST mode), then NSO_ACQUIRING and
    NSO_LOCKED — the tracker having given up (LOST for 5 frames → SEARCH) needs a new
    confirmation; a blank frame after one lost frame reports NSO_LOST."""
    rng = np.random.default_rng(3)
    dpu = _dpu()
    seq = [0.0] * 2 + [3.7] * 6 + [0.0] * 2
    wire, modes = [], []
    for k, off in enumerate(seq):
        rep = dpu.process(k, coma_frame(off, nucleus=True, rng=rng), k * 200_000_000)
        wire.append(report_to_telemetry(rep).lock_state)
        modes.append(rep.nso_mode)
    assert wire == (
        [LockState.NSO_ACQUIRING, LockState.NSO_LOCKED]
        + [LockState.COMA_ONLY] * 6
        + [LockState.NSO_ACQUIRING, LockState.NSO_LOCKED]
    )
    assert modes[2:8] == [NsoMode.LOST] * 5 + [NsoMode.SEARCH]
    blank = add_noise(np.zeros((128, 128)), rng, bias_dn=50.0, gain_e_per_dn=25.0, adc_bits=12)
    dpu.process(10, blank, 2_000_000_000)
    rep = dpu.process(11, blank, 2_200_000_000)
    assert rep.view is TargetView.NONE and rep.nso_mode is NsoMode.LOST
    assert report_to_telemetry(rep).lock_state is LockState.NSO_LOST


def test_classify_view_margin_against_peak_position() -> None:
    """Validation Test Description: a coma blob that touches the border is COMA_EDGE exactly
    when its peak is closer than the margin (2 px) to the ROI's edge, measured in the ROI's
    own coordinates (an ROI at (32, 32) to (95, 95), the nucleus at x = 102 outside it); a
    zero margin makes the same blob a nucleus; no detection is NONE."""
    rng = np.random.default_rng(5)
    img = coma_frame(1.5, nucleus=True, rng=rng)  # nucleus at x = 102, right of the ROI
    roi = Roi(32, 32, 64, 64)
    nsos, _ = detect_nsos(img, roi, 5.0, gain_e_per_dn=25.0)
    assert nsos[0].touches_border and nsos[0].peak_x_px >= 32 + 64 - 2
    assert classify_view(nsos, roi) is TargetView.COMA_EDGE
    assert classify_view(nsos, roi, edge_margin_px=0.0) is TargetView.NUCLEUS
    assert classify_view([], roi) is TargetView.NONE


def test_nso_tracker_transitions_against_the_mode_table() -> None:
    """Validation Test Description: the nucleus tracker's transitions follow the table in
    dpu_interfaces/sim/lock.py: a single sighting does not lock (ACQUISITION), a miss in
    ACQUISITION returns to SEARCH, LOST lasts max_lost_frames misses then SEARCH, a sighting
    while LOST re-locks at once; invalid settings are refused with their values."""
    t = NsoTracker(confirm_frames=3, max_lost_frames=2)
    path = []
    for seen in (True, False, True, True, True, False, False, True, False, False, False):
        t = t.step(seen)
        path.append(t.mode.name)
    assert path == [
        "ACQUISITION", "SEARCH", "ACQUISITION", "ACQUISITION", "TRACK", "LOST", "LOST",
        "TRACK", "LOST", "LOST", "SEARCH",
    ]
    assert NsoTracker(confirm_frames=1).step(True).locked
    with pytest.raises(ValueError, match="confirm_frames >= 1.*0, 5"):
        NsoTracker(confirm_frames=0)
