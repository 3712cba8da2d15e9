"""Validates harness.orchestrator.visibility: a run whose target is never there says so.

References: the pinhole projection (a camera whose boresight is 90° from the nucleus
direction, with a 5° field, cannot have the nucleus centre on its detector); the geometry of
a trajectory 1.4·10⁹ km out (the nucleus is 3·10⁻⁹ rad across: anything the DPU locks on
more than a few pixels from the true centre is not the comet); the shot- and read-noise
SNR of a summed window (σ² = S + N (read² + dark)). The shipped demo scenario's first half
second, whose NAVCAM locks on the comet, must not warn.
"""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import pytest
import yaml
from _close_scenario import close_scenario

from harness.orchestrator.loop import Orchestrator
from harness.orchestrator.visibility import target_signal_snr
from harness.report import write_report
from harness.scenario import scenario_from_dict

ROOT = Path(__file__).resolve().parents[1]
DEMO = ROOT / "campaigns" / "scenarios" / "flyby.yaml"


def _scenario(tmp: Path, **extra: Any) -> Any:
    return close_scenario(tmp, -19.5, **extra)


def _events(out: Path) -> list[dict[str, Any]]:
    return [json.loads(line) for line in (out / "events.jsonl").read_text().splitlines()]


def test_window_snr_is_shot_and_read_noise() -> None:
    """Validation Test Description: a uniform 3×3 window of radiance L with e electrons per
    unit radiance gives S = 9 L e and SNR = S / √(S + 9 (read² + dark)); pixels outside the
    window do not count; a window off the detector gives 0."""
    import numpy as np

    rad = np.zeros((16, 16))
    rad[4:7, 4:7] = 2.0
    rad[12, 12] = 1e6  # outside the window
    s = 9 * 2.0 * 50.0
    expected = s / math.sqrt(s + 9 * (10.0**2 + 3.0))
    assert target_signal_snr(rad, 5.0, 5.0, 1.0, 50.0, 10.0, 3.0) == pytest.approx(expected)
    assert target_signal_snr(rad, -40.0, 5.0, 1.0, 50.0, 10.0, 3.0) == 0.0


def test_far_trajectory_false_lock_warns(tmp_path: Path) -> None:
    """Validation Test Description: a fly-by 1.4·10⁹ km out (a trajectory in metres read as
    km). The DPU reports NSO lock on every frame — on a star the display's automatic gain
    lifted, its CoB tens of pixels from the true centre — so lock_fraction is 0.8 (1.0 but
    for the tracker's first, acquiring frame). The run
    must warn (RunSummary.warnings, status.json), log a ``lock_never_on_target`` event,
    give lock_on_target_fraction 0 in target.json and metrics.json, and the report must open
    with the warning. (Old code: no warning, no event, no such metric.)"""
    sc = _scenario(tmp_path, trajectory={
        "kind": "flyby", "v_rel_km_s": 70.0, "miss_km": 1.4e9, "t_ca_s": 0.0,
        "v_hat_N": [1.0, 0.0, 0.0], "b_hat_N": [0.0, 1.0, 0.0],
    })
    out = tmp_path / "run"
    summary = Orchestrator(sc, out).run()
    assert summary.complete, summary.error
    assert summary.warnings and "never on the comet" in summary.warnings[0]
    status = json.loads((out / "status.json").read_text())
    assert status["warnings"] == list(summary.warnings)
    ev = [e for e in _events(out) if e["event"] == "lock_never_on_target"]
    assert [e["camera"] for e in ev] == ["navcam"]
    target = json.loads((out / "target.json").read_text())
    nav = target["cameras"]["navcam"]
    # the DPU's tracker confirms a candidate after one acquiring frame (NSO_ACQUIRING, not a
    # lock), then reports NSO_LOCKED on every later frame: 4 of 5, all of them off target
    assert nav["frames"] == 5 and nav["locked"] == 4 and nav["locked_on_target"] == 0
    write_report(out)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["lock_fraction"] == 0.8  # the DPU's own state: the false lock
    assert metrics["lock_on_target_fraction"] == 0.0
    assert metrics["lock_off_target_fraction"] == 0.8  # every lock of the 5 frames
    page = (out / "report.html").read_text()
    warn_at = page.index("WARNING: NO LOCK ON THE TARGET")
    assert warn_at < page.index("<h2>Metrics</h2>")
    assert "that is not a lock on the target" in page


def test_camera_pointed_away_never_has_target_in_field(tmp_path: Path) -> None:
    """Validation Test Description: a NAVCAM on the guidance (boresight +z_B, on the
    nucleus) and a wide camera mounted 90° off (boresight +x_B, 5° field): the wide camera's
    true nucleus centre is never on its detector (pinhole: 90° ≫ the 2.5° half-field) —
    a ``target_never_in_field`` event and warning for it, target_in_field_fraction 0 — while
    the NAVCAM's is 1 and it raises nothing."""
    sc = _scenario(tmp_path, cameras=[
        {"name": "navcam", "role": "navcam", "rate_hz": 10.0},
        {"name": "side", "role": "wide", "rate_hz": 10.0, "fov_deg": 5.0,
         "boresight_B": [1.0, 0.0, 0.0]},
    ])
    out = tmp_path / "run"
    summary = Orchestrator(sc, out).run()
    assert summary.complete, summary.error
    ev = [(e["event"], e["camera"]) for e in _events(out)
          if e["event"].startswith(("target_", "lock_never"))]
    assert ev == [("target_never_in_field", "side")]
    assert len(summary.warnings) == 1 and "'side'" in summary.warnings[0]
    write_report(out)
    metrics = json.loads((out / "metrics.json").read_text())
    assert metrics["side.target_in_field_fraction"] == 0.0
    assert metrics["navcam.target_in_field_fraction"] == 1.0
    assert metrics["navcam.lock_on_target_fraction"] > 0.0
    assert metrics["target_in_field_fraction"] == 0.5  # the navigation cameras pooled


@pytest.mark.slow
def test_demo_scenario_first_half_second_does_not_warn(tmp_path: Path) -> None:
    """Validation Test Description: the shipped demo (flyby.yaml: NAVCAM, wide camera, star
    tracker looking away), its first 0.5 s with in-process DPUs and no sampled dust: no
    warning, no target event; both navigation cameras have the nucleus in field and
    detectable on every frame, and the NAVCAM's locks are on it. The star tracker never has
    it in field and that is not a warning (it is meant to look away)."""
    data = yaml.safe_load(DEMO.read_text())
    data["time"]["t_end_s"] = data["time"]["t_start_s"] + 0.5
    data["dpu"]["link"] = "inprocess"
    data["dust"]["sampled"] = False
    for cam in data["cameras"]:
        if "dpu" in cam:
            cam["dpu"]["link"] = "inprocess"
    sc = scenario_from_dict(data, str(DEMO))
    out = tmp_path / "run"
    summary = Orchestrator(sc, out).run()
    assert summary.complete, summary.error
    assert summary.warnings == ()
    assert not [e for e in _events(out) if e["event"].startswith(("target_", "lock_never"))]
    target = json.loads((out / "target.json").read_text())["cameras"]
    for name in ("navcam", "wac"):
        assert target[name]["target_in_field_fraction"] == 1.0
        assert target[name]["target_detectable_fraction"] == 1.0
    assert 0 < target["navcam"]["locked"] == target["navcam"]["locked_on_target"]
    assert target["startracker"]["target_in_field_fraction"] == 0.0
    write_report(out)
    assert "NO LOCK ON THE TARGET" not in (out / "report.html").read_text()
