"""The frame marker in the closed loop (display.frame_marker): read back from the camera in a
real-time run over the pty serial link, through the HDMI window sink, and kept out of the
DPU's measurements."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harness.display.frame_marker import MarkerLayout
from harness.display.window_sink import xvfb_screen
from harness.metrics import table_arrays
from harness.orchestrator.run import run_scenario
from harness.orchestrator.telemetry import read_rows

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "campaigns" / "scenes" / "close.yaml"


def _run(tmp: Path, name: str, overrides: dict[str, object]):  # noqa: ANN202 - RunSummary
    """A run of the close scene's fly-by (GL, seed 7) with dotted-key overrides."""
    base = tmp / "base.yaml"
    base.write_text(f"name: marker\nscene: {SCENE}\nseed: 7\nrender: {{backend: gl}}\n")
    summary, _ = run_scenario(base, tmp / name, overrides)
    return summary


def _marker(run: Path) -> dict[str, np.ndarray]:
    return table_arrays(read_rows(run / "marker.csv"))


@pytest.mark.slow
def test_display_to_exposure_latency_in_a_real_time_serial_run(tmp_path: Path) -> None:
    """Validation Test Description: 2 s of HIL real-time at 5 Hz, 64², the DPU in its own
    process on the pty serial link, marker on. Every triggered exposure must read the marker
    of the frame it was triggered for (the camera saw the frame the harness showed), its
    display-to-exposure latency must be ≥ 0 (the exposure follows the show) and no longer
    than the frame's show-to-telemetry time (the telemetry follows the exposure), which is
    the ordering the schedule imposes (show → trigger → expose → report); the telemetry ids
    match the frames. A frame whose tick began after its slot is dropped (the pacer's policy,
    tests/test_frame_drop.py): the frames shown and the frames dropped make the 10 ticks.
    Reference: the schedule itself; no timing threshold is asserted."""
    rt = {"mode": "hil-realtime", "time.t_start_s": -20.0, "time.t_end_s": -18.0}
    rt |= {"time.camera_rate_hz": 5.0, "render.size_px": 64, "dpu.link": "serial"}
    summary = _run(tmp_path, "rt", {**rt, "display.frame_marker": True})
    assert summary.complete, summary.error
    m = _marker(tmp_path / "rt")
    assert m["frame_id"].size >= 1
    assert m["frame_id"].size + summary.dropped_frames == 10
    np.testing.assert_array_equal(m["marker_frame_id"], m["frame_id"])
    lat, tm = m["display_to_exposure_ms"], m["shown_to_telemetry_ms"]
    assert np.all(np.isfinite(lat)) and np.all(lat >= 0)
    assert np.all(lat <= tm)
    assert np.all(m["render_to_shown_ms"] > 0)
    tel = table_arrays(read_rows(tmp_path / "rt" / "telemetry.csv"))
    np.testing.assert_array_equal(tel["tm_frame_id"], tel["frame_id"])


def test_marker_kept_out_of_the_dpu_measurement(tmp_path: Path) -> None:
    """Validation Test Description: the same 6-frame lock-step run (256², GL, DPU in process)
    with the marker off and on. The marker is stamped after the display's dither draws and
    the DPU blanks its window before processing, so the DPU's comet centre of brightness
    measure the comet on at least 4 frames and agree to 0.01 px (only the blanked patch's
    sky pixels differ, far from the comet), no comet centre lies in the marker's
    window, the marker of each frame is read, and the run without it writes no marker.csv."""
    lockstep = {"time.t_start_s": -20.0, "time.t_end_s": -19.4, "time.camera_rate_hz": 10.0}
    lockstep |= {"render.size_px": 256, "dpu.link": "inprocess"}
    off = _run(tmp_path, "off", lockstep)
    on = _run(tmp_path, "on", {**lockstep, "display.frame_marker": True})
    assert off.complete and on.complete
    a = table_arrays(read_rows(tmp_path / "off" / "telemetry.csv"))
    b = table_arrays(read_rows(tmp_path / "on" / "telemetry.csv"))
    assert np.count_nonzero(np.isfinite(a["cob_x_px"])) >= 4  # the DPU measured the comet
    np.testing.assert_allclose(b["cob_x_px"], a["cob_x_px"], atol=0.01)
    np.testing.assert_allclose(b["cob_y_px"], a["cob_y_px"], atol=0.01)
    x0, y0, w, h = MarkerLayout.for_image(256, 256).window
    inside = (b["cob_x_px"] >= x0 - 0.5) & (b["cob_y_px"] >= y0 - 0.5)
    assert not np.any(inside)
    m = _marker(tmp_path / "on")
    np.testing.assert_array_equal(m["marker_frame_id"], m["frame_id"])
    assert not (tmp_path / "off" / "marker.csv").exists()


@pytest.mark.gl
def test_marker_read_through_the_window_sink(tmp_path: Path) -> None:
    """Validation Test Description: a 4-frame lock-step run with ``display.sink: window`` on
    a private 64×64 Xvfb screen (8-bit display): the camera sees the X server's read-back
    of the full-screen window, and every frame's marker must read back to its frame id —
    the frame went through the HDMI path (texture, shader, swap, X screen) unchanged."""
    win = {"time.t_start_s": -20.0, "time.t_end_s": -19.2, "time.camera_rate_hz": 5.0}
    win |= {"render.size_px": 64, "dpu.link": "inprocess", "display.bit_depth": 8}
    with xvfb_screen(64, 64):
        summary = _run(
            tmp_path, "win", {**win, "display.frame_marker": True, "display.sink": "window"}
        )
    assert summary.complete, summary.error
    m = _marker(tmp_path / "win")
    assert m["frame_id"].size == 4
    np.testing.assert_array_equal(m["marker_frame_id"], m["frame_id"])
