"""End to end: a reacquisition campaign whose nucleus is never reacquired fails its threshold."""

import json
from pathlib import Path

import numpy as np
import pytest

from harness.campaigns.cli import campaign_main

ROOT = Path(__file__).resolve().parents[1]

CAMPAIGN = """
name: reacq_camera_lost
scenario: {scenario}
mode: sil
runner: harness.campaigns.reacquisition:run_kick_pair
vary:
  cases:
    - label: short
      overrides:
        time.t_start_s: -4.0
        time.t_end_s: 12.0
        cameras: [{{name: navcam, role: navcam,
                    aperture: {{centre_B_m: [0.0, 0.0, 1.0], radius_m: 0.05}}}}]
        dust.kicks: [{{t_s: 0.0, dL_Nms: [0.0, 0.5, 0.0], point_B_m: [0.0, 0.0, 1.0],
                      mass_kg: 1.0e-5}}]
  grid:
    # the same small kick, once into the NAVCAM's aperture (the camera is lost, no wide-angle
    # camera to hand over to) and once 0.5 m beside it
    dust.kicks[0].point_B_m: [[0.0, 0.0, 1.0], [0.5, 0.0, 1.0]]
monte_carlo: {{seeds: 1, base_seed: 2000}}
# reacquisition_time_s is left out: a run without it would be a failed run (the engine's
# rule for a missing metric) and the verdict would fail before the threshold is looked at
metrics: [reacquired, lock_lost_s, peak_boresight_error_deg]
thresholds:
  - {{metric: reacquired, stat: min, ge: 1.0}}
"""


@pytest.mark.slow
def test_camera_lost_never_reacquired_fails_the_threshold(tmp_path: Path) -> None:
    """Validation Test Description: two 16 s runs of the reacquisition scenario with the same
    0.5 N m s kick at closest approach (which alone keeps the lock), each paired with its
    control run: where the grain strikes the NAVCAM's aperture the camera is lost for good
    and there is no wide-angle camera, so the nucleus is never re-locked: reacquired = 0,
    no reacquisition_time_s, lock lost for the rest of the run (≥ 11 s of the 12 s left),
    the pointing mode logs lock_lost → search, and the campaign's threshold min(reacquired)
    ≥ 1 fails (exit status 1). The grain beside the aperture: reacquired, lock never lost."""
    yaml_path = tmp_path / "c.yaml"
    scenario = ROOT / "campaigns" / "scenarios" / "reacquisition.yaml"
    yaml_path.write_text(CAMPAIGN.format(scenario=scenario))
    rc = campaign_main([str(yaml_path), "--out", str(tmp_path / "out"), "--workers", "1"])
    assert rc == 1
    (camp,) = [p for p in (tmp_path / "out").iterdir() if p.is_dir()]
    hit = json.loads((camp / "run_00000" / "reacquisition.json").read_text())
    miss = json.loads((camp / "run_00001" / "reacquisition.json").read_text())
    assert hit["reacquired"] == 0.0 and hit["reacquisition_time_s"] != hit["reacquisition_time_s"]
    assert hit["lock_lost_s"] >= 11.0
    events = [json.loads(x) for x in (camp / "run_00000" / "events.jsonl").read_text().split("\n")
              if x]
    kinds = [e["event"] for e in events]
    assert "dust_hit" in kinds and "lock_lost" in kinds and "relocked" not in kinds
    assert miss["reacquired"] == 1.0 and miss["lock_lost_s"] == 0.0
    report = json.loads((camp / "report.json").read_text())
    checks = report["verdict"]["checks"]
    assert [c["passed"] for c in checks if c["metric"] == "reacquired"] == [False]
    assert report["verdict"]["failed_runs"] == [] and not report["verdict"]["passed"]


@pytest.mark.slow
def test_undisturbed_tracking_and_coma_only_frames_in_the_closed_loop(tmp_path: Path) -> None:
    """Validation Test Description: the reacquisition scenario (70 km/s, 1000 km, 128² GL
    NAVCAM at 5 Hz, agile preset, PD with the filter's rate and acceleration feed-forward)
    from −20 s: from −10 s to the kick at closest approach the boresight stays within 0.05° of
    the true nucleus (the README's undisturbed figure; 0.82° at CA when the reference led
    the state by a tick). Then a 10 N m s kick about y_B at t = 0 throws the nucleus out of
    the field: every camera frame whose true nucleus pixel lies outside the 128² sensor has
    no nucleus lock (COMA_ONLY or another non-lock state, never NSO_LOCKED/FULL_LOCK) and
    no valid LOS reaches the filter (checked a tick later, the link's latency); there are at
    least three such frames, at least one of them reported as COMA_ONLY."""
    from harness.metrics import NUCLEUS_LOCK_STATES, table_arrays
    from harness.orchestrator.run import run_scenario
    from harness.orchestrator.telemetry import read_rows

    scenario = ROOT / "campaigns" / "scenarios" / "reacquisition.yaml"
    run_scenario(scenario, tmp_path / "run", {
        "time.t_start_s": -20.0, "time.t_end_s": 8.0,
        "dust.kicks": [{"t_s": 0.0, "dL_Nms": [0.0, 10.0, 0.0]}],
    }, seed=2000)
    tel = table_arrays(read_rows(tmp_path / "run" / "telemetry.csv"))
    t = tel["t_s"]
    before = (t >= -10.0) & (t <= 0.0)
    assert np.degrees(tel["boresight_error_rad"][before].max()) <= 0.05
    x, y = tel["x_true_px"], tel["y_true_px"]
    outside = (t > 0.0) & ~((x >= 0) & (x <= 127) & (y >= 0) & (y <= 127))
    assert outside.sum() >= 3
    assert not np.isin(tel["lock_state"][outside], NUCLEUS_LOCK_STATES).any()
    # a LOS arrives one tick after its frame (50 ms latency): ticks whose frame and the one
    # before were outside
    both = outside & np.concatenate([[False], outside[:-1]])
    assert not (tel["meas_valid"][both] > 0.5).any()
    assert (tel["lock_state"][outside] == "COMA_ONLY").any()
