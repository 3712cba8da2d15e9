"""Validates harness.orchestrator: the closed loop end to end on short runs.

References: the loop's own determinism contract (same scenario and seed ⇒ bit-identical
telemetry.csv, SHA-256 compared), the wire protocol (an in-process DPU and the sim-DPU
process over a pty serial link give the same telemetry), the true nucleus geometry (the
measured centre of brightness stays within the nucleus's angular radius through closest
approach, as in the seed paper), and the run store's crash contract (a killed run leaves a
readable partial table and a report marked incomplete).
"""

from __future__ import annotations

import hashlib
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from harness.metrics import table_arrays
from harness.orchestrator.run import run_scenario
from harness.orchestrator.telemetry import read_rows
from harness.report import write_report
from renderer.config_yaml import ConfigError

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "campaigns" / "scenes" / "close.yaml"


def _scenario(tmp: Path, name: str, body: str) -> Path:
    p = tmp / f"{name}.yaml"
    p.write_text(f"name: {name}\nscene: {SCENE}\n" + body)
    return p


SHORT = """\
seed: 7
time: {t_start_s: -20.0, t_end_s: -18.8, camera_rate_hz: 10.0}
render: {backend: gl, size_px: 64}
dpu: {link: inprocess}
"""


def _sha(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_same_seed_gives_bit_identical_telemetry(tmp_path: Path) -> None:
    """Validation Test Description: a 12-frame lock-step run (GL renderer, sampled dust,
    noisy camera, EKF) twice with seed 7 gives byte-identical telemetry.csv; seed 8 differs."""
    sc = _scenario(tmp_path, "det", SHORT)
    s1, _ = run_scenario(sc, tmp_path / "a")
    s2, _ = run_scenario(sc, tmp_path / "b")
    s3, _ = run_scenario(sc, tmp_path / "c", seed=8)
    assert s1.complete and s2.complete and s3.complete
    assert s1.frames == 12
    assert _sha(tmp_path / "a" / "telemetry.csv") == _sha(tmp_path / "b" / "telemetry.csv")
    assert _sha(tmp_path / "a" / "telemetry.csv") != _sha(tmp_path / "c" / "telemetry.csv")


@pytest.mark.slow
def test_serial_link_matches_in_process_and_loses_nothing(tmp_path: Path) -> None:
    """Validation Test Description: the same 12 frames with the sim-DPU as a separate
    process on a pty serial link: every frame's telemetry carries its frame id, no packet is
    lost or stale, and telemetry.csv is byte-identical to the in-process run (the pipeline
    is seeded and the in-process path round-trips the wire encoding)."""
    inproc = _scenario(tmp_path, "inproc", SHORT)
    serial = _scenario(tmp_path, "serial", SHORT.replace("link: inprocess", "link: serial"))
    a, _ = run_scenario(inproc, tmp_path / "a")
    b, _ = run_scenario(serial, tmp_path / "b")
    assert a.complete and b.complete, b.error
    assert b.packets_lost == 0 and b.stale_responses == 0
    tel = table_arrays(read_rows(tmp_path / "b" / "telemetry.csv"))
    np.testing.assert_array_equal(tel["tm_frame_id"], tel["frame_id"])
    assert _sha(tmp_path / "a" / "telemetry.csv") == _sha(tmp_path / "b" / "telemetry.csv")


@pytest.mark.slow
def test_cob_error_stays_inside_the_nucleus_through_closest_approach(tmp_path: Path) -> None:
    """Validation Test Description: closed loop through closest approach of the 70 km/s,
    1000 km fly-by (t = −2 s … +2 s, 256², GL, noisy camera, EKF, dust): the measured
    centre of brightness is reported every frame, its angular error stays below the
    67P-like nucleus's angular radius (1.6 km / range) — the seed paper's criterion — and
    the boresight stays within 0.5° of the nucleus."""
    sc = _scenario(
        tmp_path,
        "ca",
        "seed: 3\ntime: {t_start_s: -2.0, t_end_s: 2.0, camera_rate_hz: 10.0}\n"
        "render: {backend: gl, size_px: 256}\ndpu: {link: inprocess}\n",
    )
    summary, report = run_scenario(sc, tmp_path / "run")
    assert summary.complete
    tel = table_arrays(read_rows(tmp_path / "run" / "telemetry.csv"))
    err = np.hypot(tel["cob_alpha_rad"], tel["cob_beta_rad"])
    assert np.all(np.isfinite(err))
    angular_radius = 1.62 / tel["range_km"]
    assert np.all(err < angular_radius)
    assert np.degrees(tel["boresight_error_rad"].max()) < 0.5
    html = report.read_text()
    assert "INCOMPLETE" not in html and "fig_errors.png" in html
    for fig in ("fig_errors", "fig_shutter", "fig_pointing", "fig_nav", "fig_roi_strip"):
        assert (tmp_path / "run" / f"{fig}.png").stat().st_size > 1000


@pytest.mark.slow
def test_killed_run_keeps_its_rows_and_reports_incomplete(tmp_path: Path) -> None:
    """Validation Test Description: `comet-hil run` SIGKILLed once telemetry.csv holds ≥ 5
    rows: the table reads back with every complete row (ticks 0, 1, 2, … in order), and
    `comet-hil report` writes a report marked INCOMPLETE with its figures."""
    sc = _scenario(tmp_path, "kill", SHORT.replace("t_end_s: -18.8", "t_end_s: 10.0"))
    out = tmp_path / "run"
    env = dict(os.environ, PYTHONPATH=str(ROOT))
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness.cli", "run", str(sc), "--out", str(out), "--quiet"],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    try:
        deadline = time.monotonic() + 120
        while time.monotonic() < deadline:
            tel_path = out / "telemetry.csv"
            if tel_path.exists() and tel_path.read_text().count("\n") >= 6:
                break
            time.sleep(0.2)
        else:
            pytest.fail("the run never wrote 5 rows")
    finally:
        os.kill(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    cols = read_rows(out / "telemetry.csv")
    ids = [int(v) for v in cols["tick"]]
    assert len(ids) >= 5 and ids == list(range(len(ids)))
    report = write_report(out)
    html = report.read_text()
    assert "INCOMPLETE RUN" in html and "fig_errors.png" in html


def test_scenario_with_an_unknown_key_names_the_line(tmp_path: Path) -> None:
    """Validation Test Description: a scenario with a misspelt key is refused before any
    frame runs, with a message naming the file, the line and the key."""
    sc = _scenario(tmp_path, "bad", "seed: 1\ndpu:\n  link: serial\n  latncy_ms: 5\n")
    with pytest.raises(ConfigError, match=r"bad.yaml:6: dpu.latncy_ms: unknown key"):
        run_scenario(sc, tmp_path / "run")


def test_overrides_reach_the_loop(tmp_path: Path) -> None:
    """Validation Test Description: a dotted-key override (`comet.activity: 0`) reaches
    every component: the resolved scenario records it, and with no dust there are no dust
    impulses (the swarm's mean ΔL is exactly 0 every frame, while at activity 1 it is > 0
    every frame, since the same coma model feeds the dust impacts)."""
    import json

    sc = _scenario(tmp_path, "ov", SHORT)
    run_scenario(sc, tmp_path / "a")
    run_scenario(sc, tmp_path / "b", overrides={"comet.activity": 0.0})
    assert json.loads((tmp_path / "b" / "scenario.json").read_text())["comet"]["activity"] == 0.0
    swarm_a = table_arrays(read_rows(tmp_path / "a" / "telemetry.csv"))["swarm_dL_Nms"]
    swarm_b = table_arrays(read_rows(tmp_path / "b" / "telemetry.csv"))["swarm_dL_Nms"]
    assert np.all(swarm_a > 0) and np.all(swarm_b == 0)


@pytest.mark.slow
def test_free_running_and_real_time_modes_run_on_the_wall_clock(tmp_path: Path) -> None:
    """Validation Test Description: 2 s of fly-by at 5 Hz, 64², DPU over the pty serial
    link. SIL free-running (the DPU exposes the latest displayed frame on its own clock):
    the run completes, takes at least its 2 s of simulated time on the wall clock, and
    free_running.json accounts for every shown frame (exposed + dropped = shown). HIL
    real-time (triggered, wall-clock paced): telemetry ids match the frames and
    timing.csv has a deadline flag per frame, its misses counted in status.json."""
    body = SHORT.replace(
        "t_end_s: -18.8, camera_rate_hz: 10.0", "t_end_s: -18.0, camera_rate_hz: 5.0"
    )
    body = body.replace("link: inprocess", "link: serial")
    free = _scenario(tmp_path, "free", body + "mode: sil-free\n")
    t0 = time.monotonic()
    s_free, _ = run_scenario(free, tmp_path / "free")
    assert s_free.complete, s_free.error
    assert time.monotonic() - t0 >= 2.0
    import json

    fr = json.loads((tmp_path / "free" / "free_running.json").read_text())
    assert fr["frames_shown"] == 10
    assert fr["frames_exposed"] + fr["frames_dropped"] == fr["frames_shown"]
    assert fr["frames_exposed"] >= 2  # on its own clock: some frames are dropped, as on hardware
    rt = _scenario(tmp_path, "rt", body + "mode: hil-realtime\n")
    s_rt, _ = run_scenario(rt, tmp_path / "rt")
    assert s_rt.complete, s_rt.error
    timing = table_arrays(read_rows(tmp_path / "rt" / "timing.csv"))
    assert timing["deadline_missed"].size == 10
    status = json.loads((tmp_path / "rt" / "status.json").read_text())
    assert status["deadline_misses"] == int(timing["deadline_missed"].sum())
    tel = table_arrays(read_rows(tmp_path / "rt" / "telemetry.csv"))
    np.testing.assert_array_equal(tel["tm_frame_id"], tel["frame_id"])
