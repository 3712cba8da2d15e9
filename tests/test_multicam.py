"""Validates several cameras in one closed loop (harness.orchestrator.loop with
harness.orchestrator.cameras): a 3-camera 70 km/s fly-by in SIL lock-step, each camera's
telemetry tied to its own frame ids, the report's summary of each camera and the fused
estimate, and the NAVCAM lost at closest approach − 30 s.

References: the loop's schedule contract (a camera of period T exposes at t0 + n·T exactly,
its DPU answers with the frame id it was shown, effects.jsonl has one record per camera
frame), the true nucleus direction (pointing errors), and the scripted failure (its time,
the hand-over of the pointing to the wide-angle camera and the report's marks).
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from harness.metrics import table_arrays
from harness.orchestrator.loop import Orchestrator
from harness.orchestrator.telemetry import read_rows
from harness.report import write_report
from harness.scenario import scenario_from_dict
from renderer.nucleus import equivalent_radius_km
from renderer.scene_yaml import load_scene

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "campaigns" / "scenes" / "close.yaml"
_NS = 1_000_000_000

NAV = {"name": "navcam", "role": "navcam", "dpu": {"link": "inprocess", "latency_ms": 50.0}}
WAC = {
    "name": "wac",
    "role": "wide",
    "fov_deg": 30.0,
    "dpu": {"link": "inprocess", "latency_ms": 80.0, "centroid_sigma_px": 1.5,
            "onboard_mag_limit": 5.0},
}
ST = {
    "name": "startracker",
    "role": "star_tracker",
    "intrinsics": {"focal_length_mm": 50.0, "f_number": 1.2},
    "size_px": 256,
    "rate_hz": 4.0,
    "boresight_B": [0.0, 0.866, -0.5],
    "camera": {"gain_e_per_dn": 2.0},
    "dpu": {"link": "inprocess", "latency_ms": 100.0, "onboard_mag_limit": 6.5},
}


def _run(
    out: Path, cameras: list[dict], t0: float, t1: float, seed: int = 1, size_px: int = 128
) -> Orchestrator:
    data = {
        "scene": str(SCENE),
        "seed": seed,
        "trajectory": {"v_rel_km_s": 70.0, "miss_km": 1000.0},
        "time": {"t_start_s": t0, "t_end_s": t1},
        "render": {"backend": "gl", "size_px": size_px},
        "gnc": {"nav_sigma_r_km": 2.0},
        "cameras": cameras,
    }
    orch = Orchestrator(scenario_from_dict(data, str(out / "scenario.yaml")), out)
    summary = orch.run()
    assert summary.complete, summary.error
    return orch


def test_three_cameras_complete_with_telemetry_tied_to_frame_ids(tmp_path: Path) -> None:
    """Validation Test Description: a NAVCAM (10 Hz), a wide-angle camera (30°, 10 Hz) and a
    star tracker (4 Hz, 30° off the orbit normal) fly 2 s of the 70 km/s fly-by in SIL
    lock-step on a 20 Hz loop (gcd of 100 and 250 ms): every camera has exactly its number
    of frames, frame n at t0 + n·T exactly (integer ns), its DPU's telemetry carries frame
    id n, effects.jsonl has one record per camera frame with the same ids, the loop table
    names the frame of the first camera on the ticks it exposed, both navigation cameras'
    LOS reach the filter, the star tracker solves its attitude on ≥ 6 of its 8 frames with a
    median ≥ 20 identified stars, its solutions reach the attitude estimate, and the
    boresight stays on the nucleus (< 0.1°). The report's summary at the top has a row per
    camera and one for the fused estimate, whose LOS error is the RMS of the loop table's
    (numpy), the star tracker's median DPU attitude error that of its table, and the
    fraction of NAVCAM frames whose CoB is inside the nucleus's angular radius (the 67P-like
    mesh's equal-volume radius over the range) that of its table."""
    orch = _run(tmp_path, [NAV, WAC, ST], -31.0, -29.0)
    assert orch.dt_ns == 50_000_000 and orch.n_ticks == 40
    t0_ns = orch.t0_ns
    periods = {"navcam": 100_000_000, "wac": 100_000_000, "startracker": 250_000_000}
    effects = [json.loads(x) for x in (tmp_path / "effects.jsonl").read_text().splitlines()]
    for name, period in periods.items():
        cam = table_arrays(read_rows(tmp_path / "cameras" / f"{name}.csv"))
        n = 40 * 50_000_000 // period
        np.testing.assert_array_equal(cam["frame_id"], np.arange(n))
        np.testing.assert_array_equal(cam["tm_frame_id"], cam["frame_id"])
        t_ns = np.rint(cam["t_s"] * _NS).astype(np.int64)
        np.testing.assert_array_equal(t_ns, t0_ns + np.arange(n) * period)
        ids = [e["frame_id"] for e in effects if e["camera"] == name]
        assert ids == list(range(n))
    tel = table_arrays(read_rows(tmp_path / "telemetry.csv"))
    fired = tel["cam_fired"] > 0.5
    np.testing.assert_array_equal(np.flatnonzero(fired), np.arange(0, 40, 2))
    np.testing.assert_array_equal(tel["frame_id"][fired], np.arange(20))
    np.testing.assert_array_equal(tel["frame_id"][~fired], -1)
    np.testing.assert_array_equal(tel["tick"], np.arange(40))
    info = json.loads((tmp_path / "cameras.json").read_text())
    by = {c["name"]: c for c in info["cameras"]}
    assert by["navcam"]["accepted"] > 10 and by["wac"]["accepted"] > 10
    # The star tracker, 120° off the nucleus, sees ~40 catalogue stars on a coma background
    # that varies by ±35 % across its field: detected against the local background it
    # solves on (nearly) every frame; with one global median and MAD it found 4 (≤ 1 of 8).
    assert by["startracker"]["attitude_updates"] >= 6
    st = table_arrays(read_rows(tmp_path / "cameras" / "startracker.csv"))
    assert np.median(st["n_stars"][st["q_dpu_valid"] > 0.5]) >= 20
    assert np.degrees(tel["boresight_error_rad"].max()) < 0.1
    # the report's summary at the top: each camera's errors beside the fused estimate's
    page = write_report(tmp_path).read_text()
    summary = page[page.index("Summary: each camera and the fused estimate"):
                   page.index("Camera details")]
    for name in ("navcam", "wac", "startracker", "fused estimate"):
        assert f"<b>{name}</b>" in summary
    assert "fig_cameras.png" in summary and "for the best single camera" in summary
    m = json.loads((tmp_path / "metrics.json").read_text())
    fused = np.sqrt(np.mean(tel["los_err_rad"] ** 2)) * 1e6
    assert m["fused_los_error_rms_urad"] == pytest.approx(fused, rel=1e-12)
    assert f"{fused:.4g}" in summary
    att = np.degrees(st["dpu_att_err_rad"][np.isfinite(st["dpu_att_err_rad"])]) * 3600.0
    assert m["startracker.dpu_attitude_error_median_arcsec"] == pytest.approx(np.median(att))
    # "inside the nucleus": CoB error below R/range, R the mesh's equal-volume radius
    nav = table_arrays(read_rows(tmp_path / "cameras" / "navcam.csv"))
    r_km = equivalent_radius_km(load_scene(SCENE).comet.nucleus)
    inside = np.hypot(nav["cob_alpha_rad"], nav["cob_beta_rad"]) < r_km / nav["range_km"]
    assert m["navcam.cob_inside_nucleus_fraction"] == pytest.approx(np.mean(inside))
    assert np.mean(inside) > 0.5


@pytest.mark.slow
def test_navcam_lost_at_ca_minus_30s_pointing_goes_on_with_the_wide_angle_camera(
    tmp_path: Path,
) -> None:
    """Validation Test Description: the NAVCAM fails at closest approach − 30 s and comes
    back at − 26.5 s; the wide-angle camera is co-aligned with it. After the failure
    the NAVCAM delivers nothing (its rows are marked failed, no telemetry), the pointing
    passes to the wide-angle camera (guide_switch event), whose LOS carries the navigation
    (navigation_on event) and whose boresight stays on the true nucleus within 0.1° (the
    wide-angle camera's LOS alone keeps the loop pointing); after the return the NAVCAM is
    reacquired and takes
    the pointing back. The report marks the failure and the reacquisition."""
    wac = WAC
    nav = {**NAV, "failures": [{"t_s": -30.0, "until_s": -26.5}]}
    orch = _run(tmp_path, [nav, wac], -31.0, -25.5)
    events = orch.events
    kinds = [(e["event"], e["camera"]) for e in events]
    assert ("failed", "navcam") in kinds
    assert ("guide_switch", "wac") in kinds
    assert ("navigation_on", "wac") in kinds
    assert ("recovered", "navcam") in kinds and ("reacquired", "navcam") in kinds
    assert ("guide_switch", "navcam") in kinds
    fail = next(e for e in events if e["event"] == "failed")
    assert fail["t_s"] == pytest.approx(-30.0, abs=1e-9)
    cam = table_arrays(read_rows(tmp_path / "cameras" / "navcam.csv"))
    down = (cam["t_s"] >= -30.0) & (cam["t_s"] < -26.5)
    assert np.all(cam["failed"][down] == "camera") and np.all(cam["telemetry"][down] == 0)
    tel = table_arrays(read_rows(tmp_path / "telemetry.csv"))
    on_wac = (tel["t_s"] >= -30.0) & (tel["t_s"] < -26.5)
    assert np.all(tel["guide_camera"][on_wac] == "wac")
    assert np.degrees(tel["boresight_error_rad"][on_wac].max()) < 0.1
    wac_tab = table_arrays(read_rows(tmp_path / "cameras" / "wac.csv"))
    assert np.all(np.isfinite(wac_tab["los_err_rad"][wac_tab["t_s"] >= -30.0]))
    html = write_report(tmp_path).read_text()
    assert "Events: failures and reacquisitions" in html
    assert "failed" in html and "reacquired" in html and "fig_cameras.png" in html
    assert (tmp_path / "fig_cameras.png").stat().st_size > 1000


@pytest.mark.slow
def test_dust_grain_in_the_navcam_aperture_over_serial_links(tmp_path: Path) -> None:
    """Validation Test Description: the NAVCAM and the co-aligned wide-angle camera run
    with their simulated DPUs over their own pty serial links; a grain (a scripted impact of
    1e-5 N m s) strikes the shield at CA − 30 s 2 cm from the centre of the NAVCAM's 4 cm
    aperture disc (gnc.dust impact point, |p − c| ≤ r) and 20 cm from the wide-angle
    camera's. The NAVCAM is lost from that tick on (dust_hit and failed events, cause
    dust_hit; no telemetry after it), the pointing passes to the wide-angle camera, whose LOS
    carries the navigation and keeps its boresight on the true nucleus within 0.1°; the
    wide-angle camera is not hit; no packet is lost on either link; the report marks the hit."""
    nav = {**NAV, "dpu": {**NAV["dpu"], "link": "serial"},
           "aperture": {"centre_B_m": [-1.0, 0.3, 0.2], "radius_m": 0.04}}
    wac = {**WAC, "dpu": {**WAC["dpu"], "link": "serial"},
           "aperture": {"centre_B_m": [-1.0, 0.1, 0.2], "radius_m": 0.03}}
    data = {
        "scene": str(SCENE),
        "seed": 4,
        "trajectory": {"v_rel_km_s": 70.0, "miss_km": 1000.0},
        "time": {"t_start_s": -31.0, "t_end_s": -28.5},
        "render": {"backend": "gl", "size_px": 128},
        "gnc": {"nav_sigma_r_km": 2.0},
        "dust": {"kicks": [{"t_s": -30.0, "dL_Nms": [0.0, 1e-5, 0.0],
                            "point_B_m": [-1.0, 0.3, 0.22], "mass_kg": 1e-6}]},
        "cameras": [nav, wac],
    }
    orch = Orchestrator(scenario_from_dict(data, str(tmp_path / "scenario.yaml")), tmp_path)
    summary = orch.run()
    assert summary.complete, summary.error
    assert summary.packets_lost == 0 and summary.stale_responses == 0
    kinds = [(e["event"], e["camera"]) for e in orch.events]
    assert ("dust_hit", "navcam") in kinds and ("dust_hit", "wac") not in kinds
    fail = next(e for e in orch.events if e["event"] == "failed")
    assert fail["camera"] == "navcam" and fail["cause"] == "dust_hit"
    assert ("guide_switch", "wac") in kinds and ("navigation_on", "wac") in kinds
    cam = table_arrays(read_rows(tmp_path / "cameras" / "navcam.csv"))
    after = cam["t_s"] >= -30.0 - 1e-9  # the frame exposed at the instant of the hit is lost
    assert after.sum() >= 10
    assert np.all(cam["failed"][after] == "camera") and np.all(cam["telemetry"][after] == 0)
    assert np.all(cam["telemetry"][~after] == 1)
    tel = table_arrays(read_rows(tmp_path / "telemetry.csv"))
    on_wac = tel["t_s"] > -29.9
    assert np.all(tel["guide_camera"][on_wac] == "wac")
    assert np.degrees(tel["boresight_error_rad"][on_wac].max()) < 0.1
    html = write_report(tmp_path).read_text()
    assert "dust_hit" in html and "fig_cameras.png" in html


@pytest.mark.gl
def test_navcam_under_the_coma_reports_no_false_lost_in_space_attitude(tmp_path: Path) -> None:
    """Validation Test Description: the demo's NAVCAM (5°, 512²) for its first 5 s at
    10⁴ km — a coma-bright field with one or two real stars and a few spurious detections —
    reports no attitude, or only one within 60″ of the truth. Before lost-in-space needed a
    fourth star (Mortari's pyramid) the same 50 frames gave two 3-star "solutions" 155° and
    109° off, and the full demo ~100."""
    _run(tmp_path, [NAV], -142.5, -137.5, size_px=512)
    nav = table_arrays(read_rows(tmp_path / "cameras" / "navcam.csv"))
    assert nav["q_dpu_valid"].size == 50
    err = nav["dpu_att_err_rad"][nav["q_dpu_valid"] > 0.5]
    assert np.all(np.degrees(err) * 3600.0 < 60.0), np.degrees(err)
