"""The nightly history table and the campaign comparison: recording finished campaigns with
their commit (idempotently, into a fresh or an existing database), the statistics and
deltas against independent references, units from metric names, the fly-by timeline's
marks, and the routes' authentication."""

from __future__ import annotations

import json
import subprocess
from pathlib import Path

import numpy as np
import pytest
from campaign_fixtures import DATA_DIR, pg_url, store_url, toy_campaign_text  # noqa: F401
from fastapi.testclient import TestClient
from scipy.stats import ttest_ind
from service_fixtures import AUTH, service_settings

from harness.campaigns.compare import (
    Stats,
    compare_campaigns,
    compare_with_baseline,
    group_runs,
    unit_of,
)
from harness.campaigns.engine import CampaignEngine
from harness.campaigns.history import HistoryError, HistoryStore, checkout_commit
from harness.campaigns.result_plots import run_timeline
from harness.campaigns.schema import parse_campaign_text
from harness.campaigns.store import RunView, Store
from harness.service.app import create_app
from harness.service.routes.page_html import progress_text

THRESHOLDS = "thresholds:\n  - {metric: peak_i_over_f, stat: max, le: 3.0e-4}\n"


def _run(store: Store, tmp: Path, text: str) -> str:
    engine = CampaignEngine(store, tmp / "out")
    cid = engine.create(parse_campaign_text(text), text, DATA_DIR)
    assert engine.run(cid) == "completed"
    return cid


def test_history_records_a_finished_campaign_with_its_commit(
    tmp_path: Path, store_url: str  # noqa: F811
) -> None:
    """Validation Test Description: a finished 4-run toy campaign recorded at a commit
    comes back with that commit, 4/4 succeeded, each metric's mean and sample σ (ddof 1)
    equal to numpy's over the runs to 1e-12 relative, the unit from the name, and the
    verdict's check; recording it again replaces the row (one entry, not two); a second
    campaign of the same name is the second night, oldest first. On SQLite and PostgreSQL."""
    store = Store(store_url)
    history = HistoryStore(store)
    cid = _run(store, tmp_path, toy_campaign_text(name="nightly-toy", extra=THRESHOLDS))
    entry = history.record(cid, "a" * 40, dirty=True)
    runs = store.runs(cid)
    peaks = np.array([r.metrics["peak_i_over_f"] for r in runs])
    assert entry.commit == "a" * 40 and entry.dirty
    assert (entry.n_runs, entry.n_succeeded, entry.passed) == (4, 4, True)
    stats = entry.metrics["peak_i_over_f"]
    assert stats["mean"] == pytest.approx(peaks.mean(), rel=1e-12)
    assert stats["std"] == pytest.approx(peaks.std(ddof=1), rel=1e-12)
    assert stats["unit"] == "I/F" and stats["n"] == 4
    assert entry.checks[0]["metric"] == "peak_i_over_f" and entry.checks[0]["passed"]
    history.record(cid, "b" * 40)
    assert [e.commit for e in history.entries("nightly-toy")] == ["b" * 40]
    cid2 = _run(store, tmp_path, toy_campaign_text(name="nightly-toy", extra=THRESHOLDS))
    history.record(cid2, "c" * 40)
    assert [e.campaign_id for e in history.entries("nightly-toy")] == [cid, cid2]
    assert history.names() == [("nightly-toy", 2)]
    store.close()


def test_history_table_is_added_to_an_existing_database_idempotently(tmp_path: Path) -> None:
    """Validation Test Description: a store database created without the history table
    (as every database before this change) gains it on the first HistoryStore, a second
    HistoryStore on the same database neither fails nor loses the recorded row, and an
    unfinished or unknown campaign is refused with a sentence naming it."""
    url = f"sqlite:///{tmp_path / 'old.db'}"
    store = Store(url)
    cid = _run(store, tmp_path, toy_campaign_text(name="old"))
    HistoryStore(store).record(cid, "d" * 40)
    again = HistoryStore(Store(url))
    assert [e.commit for e in again.entries("old")] == ["d" * 40]
    with pytest.raises(HistoryError, match="no campaign with id 'nope'"):
        again.record("nope", "e" * 40)
    engine = CampaignEngine(store, tmp_path / "out")
    text = toy_campaign_text(name="queued")
    queued = engine.create(parse_campaign_text(text), text, DATA_DIR)
    with pytest.raises(HistoryError, match="is queued; only a finished campaign"):
        again.record(queued, "e" * 40)


def test_checkout_commit_against_git() -> None:
    """Validation Test Description: in this checkout the recorded commit is git's HEAD (40
    hex digits); outside any checkout it is 'unknown'."""
    head = subprocess.run(["git", "rev-parse", "HEAD"], capture_output=True, text=True,
                          check=True, cwd=DATA_DIR).stdout.strip()
    commit, _ = checkout_commit(DATA_DIR)
    assert commit == head and len(commit) == 40
    assert checkout_commit("/") == ("unknown", False)


def _view_runs(values: dict[str, list[float]], label: str = "base") -> list[RunView]:
    n = len(next(iter(values.values())))
    return [
        RunView(i, label, "succeeded", {}, i, 1, {k: v[i] for k, v in values.items()}, {},
                None, "/nonexistent", "", None, None)
        for i in range(n)
    ]


def test_delta_and_spread_against_welch_t(tmp_path: Path) -> None:
    """Validation Test Description: compare_campaigns' delta is mean(A) − mean(B) and its
    z is scipy's Welch t statistic (ttest_ind, equal_var=False) to 1e-12; with a 'le'
    threshold a delta of +3.9 se marks A worse (identical runs: se 0, no z), and the
    baseline comparison gives stat(A) − baseline with the allowance rel_tol·|b| + abs_tol."""
    store = Store(f"sqlite:///{tmp_path / 'c.db'}")
    text = toy_campaign_text(extra=THRESHOLDS + "baseline: {path: b.json, rel_tol: 0.1, "
                             "abs_tol: 1.0e-6}\n")
    engine = CampaignEngine(store, tmp_path / "out")
    ca = engine.create(parse_campaign_text(text), text, DATA_DIR)
    cb = engine.create(parse_campaign_text(text), text, DATA_DIR)
    va, vb = [5.0, 6.0, 7.5, 6.5], [4.0, 4.5, 4.2, 3.9]
    ra = _view_runs({"peak_i_over_f": va, "mean_i_over_f": [1.0, 1.0, 1.0, 1.0]})
    rb = _view_runs({"peak_i_over_f": vb, "mean_i_over_f": [1.0, 1.0, 1.0, 1.0]})
    a, b = store.get_campaign(ca), store.get_campaign(cb)
    assert a is not None and b is not None
    result = compare_campaigns(a, ra, b, rb)
    peak = result["metrics"][0]
    assert peak["delta"] == pytest.approx(np.mean(va) - np.mean(vb), rel=1e-12)
    t = ttest_ind(va, vb, equal_var=False).statistic
    assert peak["z"] == pytest.approx(t, rel=1e-12)
    assert peak["better"] == "lower" and peak["worse"] is True and t > 2
    same = result["metrics"][1]  # identical, no spread
    assert (same["delta"], same["se"], same["z"], same["worse"]) == (0.0, 0.0, None, None)
    assert [g["group"] for g in result["groups"]] == ["base"]
    base = compare_with_baseline(a, ra, {"peak_i_over_f:max": 7.0})["metrics"][0]
    assert base["value"] == 7.5 and base["delta"] == pytest.approx(0.5)
    assert base["allowed"] == pytest.approx(0.1 * 7.0 + 1e-6)
    assert base["worse"] is False  # 0.5 ≤ 0.700001
    store.close()


def test_stats_groups_units_and_progress() -> None:
    """Validation Test Description: Stats over [1, 2, 4] are numpy's mean and ddof-1 σ and
    ignore non-finite values; one value has no spread; runs group by case and overrides with
    seeds pooled; units come from the name's suffix; a cancelled campaign's progress does not
    count its cancelled runs as done."""
    s = Stats.of([1.0, 2.0, float("nan"), 4.0])
    assert (s.n, s.mean, s.min, s.max) == (3, pytest.approx(7 / 3), 1.0, 4.0)
    assert s.std == pytest.approx(np.std([1.0, 2.0, 4.0], ddof=1))
    assert Stats.of([3.0]).std is None and Stats.of([]).mean is None
    runs = [RunView(i, lab, "succeeded", ov, i, 1, {}, {}, None, "", "", None, None)
            for i, (lab, ov) in enumerate([("D0", {}), ("D0", {}), ("D0", {"x": 1}),
                                           ("J10", {})])]
    assert [(k, [r.run_index for r in v]) for k, v in group_runs(runs).items()] == [
        ("D0", [0, 1]), ('D0 {"x": 1}', [2]), ("J10", [3])]
    # With the case's own overrides known, only the others (grid, zip) name a group.
    assert list(group_runs(runs, {"D0": {"x": 1}})) == ["D0", "J10"]
    assert [unit_of(m) for m in ("cob_error_rms_urad", "cob_error_psd_peak_urad2_hz",
                                 "boresight_error_max_deg", "shutter_exposure_close_ms",
                                 "reacquisition_time_s", "nav_err_final_km",
                                 "attitude_error_rms_arcsec", "nav_rejected")] == [
        "µrad", "µrad²/Hz", "deg", "ms", "s", "km", "arcsec", ""]

    class V:  # the fields progress_text reads
        n_runs = 6
        counts = {"succeeded": 2, "failed": 1, "cancelled": 3}

    assert progress_text(V()) == "3 of 6 runs done (2 succeeded, 1 failed), 3 cancelled"  # type: ignore[arg-type]


def test_timeline_marks_kicks_lock_loss_reacquisition_and_failures(tmp_path: Path) -> None:
    """Validation Test Description: from a run folder's scenario.json (one kick at -2 s),
    telemetry (modes track → search → reacquire → track) and events.jsonl (a camera
    failure, a reacquisition, then a torn last line), run_timeline gives, in time order:
    kick −2 s, lock lost −1.5 s, failure −1.2 s, reacquired (telemetry) −0.5 s, reacquired
    (event) −0.4 s."""
    (tmp_path / "scenario.json").write_text(json.dumps(
        {"dust": {"kicks": [{"t_s": -2.0, "dL_Nms": [0, 1, 0]}]}}))
    modes = ["track", "track", "search", "search", "reacquire", "track"]
    times = [-2.5, -2.0, -1.5, -1.0, -0.7, -0.5]
    (tmp_path / "telemetry.csv").write_text(
        "t_s,mode\n" + "".join(f"{t},{m}\n" for t, m in zip(times, modes, strict=True)))
    (tmp_path / "events.jsonl").write_text(
        '{"t_s": -1.2, "event": "failed", "camera": "navcam"}\n'
        '{"t_s": -0.4, "event": "reacquired", "camera": "navcam"}\n{"t_s": -0.3, "ev')
    run = RunView(0, "k", "succeeded", {}, 0, 1, {}, {}, None, str(tmp_path), "", None, None)
    marks = run_timeline(run)
    assert [(m.t_s, m.kind) for m in marks] == [
        (-2.0, "kick"), (-1.5, "lock_lost"), (-1.2, "failure"), (-0.5, "reacquired"),
        (-0.4, "reacquired")]


def test_results_routes_need_the_token(tmp_path: Path) -> None:
    """Validation Test Description: every new route except the page shell and the favicon
    answers 401 'Not authenticated' without a token (the results routes' rule), and with it
    the history of an unknown name is empty, a bad name is 422, an unknown campaign 404."""
    settings = service_settings(tmp_path)
    with TestClient(create_app(settings)) as c:
        cid = "0" * 8 + "-0000-0000-0000-" + "0" * 12
        for path in (f"/pages/campaigns/{cid}", f"/campaigns/{cid}/compare/baseline",
                     f"/pages/campaigns/{cid}/compare/{cid}", "/history?campaign=x",
                     "/history/names", "/pages/history?campaign=x",
                     f"/pages/campaigns/{cid}/runs/0/report"):
            r = c.get(path)
            assert (r.status_code, r.json()) == (401, {"detail": "Not authenticated"}), path
        assert c.get("/view/campaign/x").status_code == 200
        assert c.get("/favicon.ico").headers["content-type"] == "image/x-icon"
        assert c.get("/history?campaign=none", headers=AUTH).json() == {
            "campaign": "none", "count": 0, "data": []}
        assert c.get("/history?campaign=../x", headers=AUTH).status_code == 422
        r = c.get(f"/pages/campaigns/{cid}", headers=AUTH)
        assert (r.status_code, r.json()) == (404, {"detail": "Campaign not found"})


def test_cli_record_history_on_a_fresh_database(tmp_path: Path) -> None:
    """Validation Test Description: `comet-hil campaign FILE --record-history --commit C`
    on a database that does not exist yet creates it, runs the campaign and records night 1
    at C; run again it records night 2."""
    from harness.campaigns.cli import campaign_main

    path = tmp_path / "toy.yaml"
    path.write_text(toy_campaign_text(name="cli-night").replace(
        "scenario: toy_scenario.yaml", f"scenario: {DATA_DIR / 'toy_scenario.yaml'}"))
    db = f"sqlite:///{tmp_path / 'fresh' / 'h.db'}"
    (tmp_path / "fresh").mkdir()
    args = [str(path), "--out", str(tmp_path / "o"), "--db", db, "--workers", "1",
            "--record-history", "--commit", "f" * 40]
    assert campaign_main(args) == 0
    assert campaign_main(args) == 0
    store = Store(db)
    assert [e.commit for e in HistoryStore(store).entries("cli-night")] == ["f" * 40] * 2
    store.close()

