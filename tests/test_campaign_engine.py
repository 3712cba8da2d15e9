"""The campaign engine: a full run, resume without repeats, cancel, bench locks, verdict."""

from __future__ import annotations

import threading
import time
from pathlib import Path

import pytest
from campaign_fixtures import DATA_DIR, toy_campaign_text

from harness.campaigns.benches import BenchBusyError
from harness.campaigns.engine import CampaignEngine
from harness.campaigns.runner import RunResult
from harness.campaigns.schema import parse_campaign_text
from harness.campaigns.store import Store


def _scenario_with_log(tmp: Path, sleep_s: float = 0.0) -> tuple[Path, Path]:
    log = tmp / "executions.log"
    text = (DATA_DIR / "toy_scenario.yaml").read_text()
    text = text.replace("log_path: null", f"log_path: {log}").replace(
        "sleep_s: 0.0", f"sleep_s: {sleep_s}"
    )
    path = tmp / "toy_scenario.yaml"
    path.write_text(text)
    return path, log


def test_run_resume_without_repeating_finished_runs(tmp_path: Path) -> None:
    """Validation Test Description: a campaign whose engine 'died' (2 runs recorded, one
    left running) is resumed: only the 2 unfinished runs execute (counted in the runner's
    log), the 2 finished keep their stored metrics, and the verdict (peak I/F ≤ 1) passes."""
    scenario, log = _scenario_with_log(tmp_path)
    text = toy_campaign_text(extra="thresholds: [{metric: peak_i_over_f, stat: max, le: 1.0}]\n")
    st = Store(f"sqlite:///{tmp_path / 's.db'}")
    engine = CampaignEngine(st, tmp_path / "out")
    cid = engine.create(parse_campaign_text(text), text, scenario.parent)
    fake = {0: 111.0, 1: 222.0}
    for i, v in fake.items():
        metrics = {"peak_i_over_f": 0.0, "mean_i_over_f": v}
        st.record_result(cid, i, RunResult("succeeded", metrics), 1)
    st.mark_running(cid, [2])
    assert engine.run(cid) == "completed"
    assert sorted(int(x) for x in log.read_text().split()) == [2, 3]
    runs = st.runs(cid)
    assert [r.metrics["mean_i_over_f"] for r in runs[:2]] == [111.0, 222.0]
    assert all(r.status == "succeeded" for r in runs)
    view = st.get_campaign(cid)
    assert view is not None and view.passed is True and Path(view.report["html"]).is_file()
    assert view.report["plots"]
    st.close()


def test_activity_scaling_through_the_engine(tmp_path: Path) -> None:
    """Validation Test Description: the stored peak I/F at activity 1.0 is twice that at
    0.5 (the coma column is linear in the density scale; rel 1e-12)."""
    text = toy_campaign_text(seeds=1)
    st = Store(f"sqlite:///{tmp_path / 's.db'}")
    engine = CampaignEngine(st, tmp_path / "out")
    cid = engine.create(parse_campaign_text(text), text, DATA_DIR)
    assert engine.run(cid) == "completed"
    lo, hi = (r.metrics["peak_i_over_f"] for r in st.runs(cid))
    assert hi == pytest.approx(2.0 * lo, rel=1e-12)
    st.close()


def test_cancel_stops_remaining_runs_within_seconds(tmp_path: Path) -> None:
    """Validation Test Description: a campaign of 20 runs of 1 s each is cancelled after its
    first result; the engine returns 'cancelled' within 3 s of the request and fewer than
    half of the runs executed; the others are stored as cancelled."""
    scenario, log = _scenario_with_log(tmp_path, sleep_s=1.0)
    text = toy_campaign_text(grid="{comet.activity: [0.1, 0.2, 0.3, 0.4, 0.5]}", seeds=4)
    st = Store(f"sqlite:///{tmp_path / 's.db'}")
    engine = CampaignEngine(st, tmp_path / "out")
    cid = engine.create(parse_campaign_text(text), text, scenario.parent)
    result: list[str] = []
    th = threading.Thread(target=lambda: result.append(engine.run(cid)))
    th.start()
    deadline = time.monotonic() + 30
    while not log.exists() and time.monotonic() < deadline:
        time.sleep(0.05)
    t0 = time.monotonic()
    engine.cancel(cid)
    th.join(timeout=10)
    assert result == ["cancelled"] and time.monotonic() - t0 < 3.0
    counts = st.get_campaign(cid).counts  # type: ignore[union-attr]
    assert counts.get("cancelled", 0) >= 10 and counts.get("succeeded", 0) < 10
    st.close()


def test_hil_bench_lock_and_runner_allow_list(tmp_path: Path) -> None:
    """Validation Test Description: a second HIL campaign on a busy bench raises
    BenchBusyError naming the holder; after the first completes the bench is free. A runner
    outside the allow-list is refused by name."""
    text = toy_campaign_text(seeds=1, extra="mode: hil\nbench: bench-a\n")
    st = Store(f"sqlite:///{tmp_path / 's.db'}")
    engine = CampaignEngine(st, tmp_path / "out")
    c = parse_campaign_text(text)
    first = engine.create(c, text, DATA_DIR)
    with pytest.raises(BenchBusyError, match=f"bench 'bench-a' is busy: campaign {first}"):
        engine.create(c, text, DATA_DIR)
    assert engine.run(first) == "completed"
    assert st.bench_holder("bench-a") is None
    engine.create(c, text, DATA_DIR)
    strict = CampaignEngine(st, tmp_path / "out", allowed_runners=frozenset({"a.b:c"}))
    with pytest.raises(ValueError, match="expected one of the configured runners"):
        strict.create(c, text, DATA_DIR)
    st.close()
