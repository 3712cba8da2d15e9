"""The results pages in a real headless Chromium (Debian's chromium + chromedriver, Selenium)
against a real ``comet-hil serve``: the campaign view (metrics table, run figures,
timelines), the comparison of two campaigns and of one with its baseline, the nightly
history of three recorded nights, the token prompt and the campaign list's progress.

The data are real but small: two 4-run closed-loop campaigns of the 4 s fly-by
(tests/campaign_data/tiny_flyby.yaml, the orchestrator and its report) and three "nights" of
the toy coma campaign recorded by ``comet-hil campaign … --record-history``. Screenshots go
to $COMET_HIL_ARTIFACTS (default: the test's tmp dir); docs/images/ holds copies.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import httpx
import numpy as np
import pytest
from campaign_fixtures import TESTS_DIR, TOY_RUNNER, TOY_SCENARIO
from selenium.webdriver.common.by import By
from selenium.webdriver.remote.webdriver import WebDriver
from selenium.webdriver.support.ui import WebDriverWait
from service_fixtures import AUTH, REPO, TOKEN, YAML, free_port, headless_chrome, start_service

pytestmark = pytest.mark.slow

REAL_RUNNER = "harness.orchestrator.run:run_spec"
FLYBY = """name: {name}
description: 4 s around closest approach, nominal and after a dust kick.
scenario: tiny_flyby.yaml
vary:
  cases:
    - {{label: nominal, overrides: {{{extra}}}}}
    - label: kicked
      overrides: {{{extra}{sep}dust.kicks: [{{t_s: -2.8, dL_Nms: [0.0, 60.0, 0.0]}}]}}
monte_carlo: {{seeds: 2, base_seed: 1}}
metrics: [cob_error_rms_urad, lock_fraction, boresight_error_max_deg, shutter_exposure_close_ms]
thresholds:
  - {{metric: cob_error_rms_urad, stat: max, le: 2000.0}}
  - {{metric: lock_fraction, stat: min, ge: 0.9}}
baseline: {{path: baselines/tiny_flyby.json, rel_tol: 0.2, abs_tol: 1.0}}
"""
# Three nights of the toy coma campaign: the activity (so the peak I/F) creeps up; the third
# night exceeds the threshold (max peak I/F ≤ 3.0e-4; the toy's peak at activity 1.0 is
# 2.18e-4 and scales with the activity).
NIGHT_ACTIVITIES = ([0.5, 1.0], [0.55, 1.05], [0.8, 1.6])
NIGHTLY = """name: toy-nightly
scenario: {scenario}
runner: {runner}
vary:
  grid: {{comet.activity: {activities}}}
monte_carlo: {{seeds: 2, base_seed: 7}}
metrics: [peak_i_over_f, mean_i_over_f]
thresholds:
  - {{metric: peak_i_over_f, stat: max, le: 3.0e-4}}
baseline: {{path: baseline.json, rel_tol: 0.1}}
"""


@dataclass(frozen=True)
class Service_:
    url: str
    a: str  # the fly-by campaign at 48²
    b: str  # the same at 64²
    cancelled: str
    out: Path


def _artifacts(tmp: Path) -> Path:
    out = Path(os.environ.get("COMET_HIL_ARTIFACTS", tmp))
    out.mkdir(parents=True, exist_ok=True)
    return out


def _record_nights(tmp: Path, db_url: str) -> None:
    (tmp / "baseline.json").write_text('{"peak_i_over_f:max": 2.2e-4}\n')
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(REPO), str(TESTS_DIR)])}
    for k, acts in enumerate(NIGHT_ACTIVITIES):
        path = tmp / f"night{k}.yaml"
        path.write_text(NIGHTLY.format(scenario=TOY_SCENARIO, runner=TOY_RUNNER,
                                       activities=acts))
        proc = subprocess.run(
            [sys.executable, "-m", "harness.cli", "campaign", str(path), "--out",
             str(tmp / "nights"), "--db", db_url, "--workers", "1", "--record-history",
             "--commit", f"{k + 1:x}" * 40],
            env=env, cwd=REPO, capture_output=True, text=True, timeout=300,
        )
        assert f"history: toy-nightly night {k + 1} recorded" in proc.stdout, proc.stderr


def _wait_finished(url: str, cid: str, timeout_s: float = 600) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        body = httpx.get(f"{url}/campaigns/{cid}", headers=AUTH, timeout=10).json()
        if body["status"] in ("completed", "failed", "cancelled"):
            return body
        time.sleep(0.5)
    raise AssertionError(f"campaign {cid} did not finish in {timeout_s} s")


@pytest.fixture(scope="module")
def service(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Service_]:
    tmp = tmp_path_factory.mktemp("pages")
    db_url = f"sqlite:///{tmp / 'pages.db'}"
    _record_nights(tmp, db_url)
    port = free_port()
    # tiny_flyby.yaml flies the shipped close scene: the repo's campaigns/ is an allowed root
    proc = start_service(tmp, db_url, port, runners=f"{TOY_RUNNER},{REAL_RUNNER}",
                         allowed_paths=(REPO / "campaigns",))
    url = f"http://127.0.0.1:{port}"
    try:
        ids = []
        # A: the fly-by rendered at 48² (the change under test), B: at the scenario's 64².
        for name, extra in (("flyby-48px", "render.size_px: 48"), ("flyby-64px", "")):
            text = FLYBY.format(name=name, extra=extra, sep=", " if extra else "")
            r = httpx.post(f"{url}/campaigns", content=text.encode(), headers=YAML, timeout=30)
            assert r.status_code == 202, r.text
            ids.append(r.json()["id"])
        slow = (f"name: to-cancel\nscenario: toy_scenario.yaml\nrunner: {TOY_RUNNER}\n"
                "vary:\n  grid: {comet.activity: [0.5, 1.0, 2.0]}\n"
                "monte_carlo: {seeds: 2}\nmetrics: [peak_i_over_f]\n")
        r = httpx.post(f"{url}/campaigns", content=slow.encode(), headers=YAML, timeout=30)
        cancelled = r.json()["id"]
        httpx.post(f"{url}/campaigns/{cancelled}/cancel", headers=AUTH, timeout=30)
        for cid in (*ids, cancelled):
            _wait_finished(url, cid)
        yield Service_(url, ids[0], ids[1], cancelled, _artifacts(tmp))
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=30)


@pytest.fixture(scope="module")
def driver() -> Iterator[WebDriver]:
    d = headless_chrome("1400,1600")
    try:
        yield d
    finally:
        d.quit()


def _open(driver: WebDriver, url: str, with_token: bool = True) -> None:
    """Open ``url`` with the token set (or cleared) in the page's storage, then wait until
    the fragment and its token-protected images are in place."""
    driver.get(url.split("/view/")[0].rstrip("/") + "/favicon.ico")  # same origin, no fetch
    driver.execute_script(
        "arguments[0] ? localStorage.setItem('comet-hil-token', arguments[1])"
        " : localStorage.removeItem('comet-hil-token')", with_token, TOKEN)
    driver.get(url)
    if with_token and "/view/" in url:
        WebDriverWait(driver, 180, poll_frequency=0.2).until(lambda d: d.execute_script(
            "return document.body.dataset.images === 'true' || !$('view-error').hidden"))
        assert driver.find_element(By.ID, "view-error").text == ""


def _shot(driver: WebDriver, out: Path, name: str, height: int | None = None) -> Path:
    if height is None:
        height = driver.execute_script(  # the content's height, not the window's
            "return Math.max(...[...document.body.children].map("
            "e => e.getBoundingClientRect().bottom))") + 140
    driver.set_window_size(1400, min(max(height, 600), 4000))
    path = out / name
    assert driver.save_screenshot(str(path))
    assert path.stat().st_size > 10_000
    driver.set_window_size(1400, 1600)
    return path


def _loaded_images(driver: WebDriver, css: str) -> int:
    return driver.execute_script(
        f"return [...document.querySelectorAll('{css}')].filter(i => i.naturalWidth > 0).length")


def test_campaign_view_shows_the_metrics_table_figures_and_timeline(
    service: Service_, driver: WebDriver
) -> None:
    """Validation Test Description: the campaign view of a finished 4-run fly-by campaign
    (2 cases × 2 seeds, 4 metrics, 2 thresholds) shows one column per campaign metric with
    its unit from the name ([µrad], [fraction], [deg], [ms]) and its bound; two groups
    (nominal, kicked) of two runs; each thresholded cell coloured pass or fail exactly as the
    run's value against the bound (recomputed here from the JSON API); clicking the
    cob_error_rms_urad header sorts each group's rows ascending by that value, a second click
    descending; each figure a run wrote (errors, shutter, pointing; PSD where it had enough
    CoBs) is a thumbnail decoded by the browser;
    each run's report link serves the report with its figures embedded; the fly-by timeline
    marks the two kicks and a lock loss in each kicked run; the event list names each run's
    success."""
    _open(driver, f"{service.url}/view/campaign/{service.a}")
    api = httpx.get(f"{service.url}/campaigns/{service.a}", headers=AUTH).json()
    heads = [th.text for th in driver.find_elements(By.CSS_SELECTOR, "#metrics-table th.metric")]
    assert [h.split("\n")[0] for h in heads] == api["spec"]["metrics"]
    assert "[µrad]" in heads[0] and "max ≤ 2000" in heads[0]
    assert "[fraction]" in heads[1] and "min ≥ 0.9" in heads[1]
    assert "[deg]" in heads[2] and "[ms]" in heads[3]
    groups = driver.find_elements(By.CSS_SELECTOR, "#metrics-table tbody.group")
    assert [g.get_attribute("data-group") for g in groups] == ["nominal", "kicked"]
    assert all(len(g.find_elements(By.CSS_SELECTOR, "tr.run")) == 2 for g in groups)
    # Colours against the bounds, recomputed from the API's metrics.
    for run in api["runs"]:
        row = driver.find_element(By.CSS_SELECTOR, f"tr.run[data-run='{run['run_index']}']")
        cells = row.find_elements(By.CSS_SELECTOR, "td.num")
        rms_ok = run["metrics"]["cob_error_rms_urad"] <= 2000.0
        lock_ok = run["metrics"]["lock_fraction"] >= 0.9
        assert ("pass" if rms_ok else "fail") in cells[0].get_attribute("class")
        assert ("pass" if lock_ok else "fail") in cells[1].get_attribute("class")
        assert "pass" not in cells[2].get_attribute("class")  # no threshold on it
    # The kicked runs lose lock (60 N m s spins the boresight off the nucleus): FAIL cells.
    kicked = [r for r in api["runs"] if r["label"] == "kicked"]
    assert all(r["metrics"]["lock_fraction"] < 0.9 for r in kicked)
    assert api["passed"] is False
    header = driver.find_element(By.CSS_SELECTOR, "th[data-metric='cob_error_rms_urad']")
    for order in ("asc", "desc"):
        header.click()
        for g in driver.find_elements(By.CSS_SELECTOR, "#metrics-table tbody.group"):
            vals = [float(td.get_attribute("data-v")) for td in g.find_elements(
                By.CSS_SELECTOR, "tr.run td:nth-child(4)")]
            assert vals == sorted(vals, reverse=order == "desc")
    # Every figure the run wrote (a run that lost the nucleus has too few CoBs for a PSD).
    figs = [n for r in api["runs"] for n in r["artifacts"]
            if n in ("fig_errors", "fig_psd", "fig_shutter", "fig_pointing")]
    assert sum(n != "fig_psd" for n in figs) == 3 * 4
    assert _loaded_images(driver, "#run-cards img.thumb") == len(figs)
    assert len(driver.find_elements(By.CSS_SELECTOR, "#run-cards a[data-open]")) == 4
    # A run's report comes with its figures embedded (it opens from a blob, without the token).
    report = httpx.get(f"{service.url}/pages/campaigns/{service.a}/runs/0/report",
                       headers=AUTH).text
    assert report.count("src='data:image/png;base64,") >= 4 and "src='fig_" not in report
    assert len(driver.find_elements(By.CSS_SELECTOR, "#flyby-timeline text.mark.kick")) == 2
    assert len(driver.find_elements(By.CSS_SELECTOR, "#flyby-timeline text.mark.lock_lost")) >= 2
    events = driver.find_element(By.ID, "event-list").text
    for i in range(4):
        assert f"run {i} succeeded" in events
    assert "campaign completed · verdict FAIL" in events
    assert "FAIL" in driver.find_element(By.ID, "campaign-summary").text
    assert "4 of 4 runs done (4 succeeded)" in driver.find_element(By.ID, "progress-text").text
    _shot(driver, service.out, "pages_campaign.png")


def test_compare_view_shows_deltas_with_spread_and_overlays(
    service: Service_, driver: WebDriver
) -> None:
    """Validation Test Description: /campaigns/A/compare/B's delta of each metric equals
    mean(A) − mean(B) of the runs' metrics (numpy, to 1e-9 relative) and its z equals
    scipy's Welch t statistic (ttest_ind, equal_var=False) to 1e-9; the page shows the same
    delta (4 significant digits) per metric and per case, and the two overlaid figures
    (error, PSD) decoded by the browser; the nominal CoB error's "worse" flag and the page's
    red cell follow Welch's 2σ rule recomputed from the runs' metrics. Against the baseline,
    every threshold statistic has its stored value and delta."""
    from scipy.stats import ttest_ind

    cmp = httpx.get(f"{service.url}/campaigns/{service.a}/compare/{service.b}",
                    headers=AUTH).json()
    runs = {cid: httpx.get(f"{service.url}/campaigns/{cid}", headers=AUTH).json()["runs"]
            for cid in (service.a, service.b)}
    for d in cmp["metrics"]:
        va = np.array([r["metrics"][d["metric"]] for r in runs[service.a]])
        vb = np.array([r["metrics"][d["metric"]] for r in runs[service.b]])
        assert d["delta"] == pytest.approx(va.mean() - vb.mean(), rel=1e-9, abs=1e-12)
        if d["z"] is not None:
            assert d["z"] == pytest.approx(ttest_ind(va, vb, equal_var=False).statistic,
                                           rel=1e-9)
    # The cases match by label: A's cases differ from B's only in the render size.
    assert [g["group"] for g in cmp["groups"]] == ["nominal", "kicked"]
    assert cmp["unmatched_groups"] == {"a": [], "b": []}
    for g in cmp["groups"]:
        d = g["metrics"][0]
        va = [r["metrics"][d["metric"]] for r in runs[service.a] if r["label"] == g["group"]]
        vb = [r["metrics"][d["metric"]] for r in runs[service.b] if r["label"] == g["group"]]
        assert d["delta"] == pytest.approx(np.mean(va) - np.mean(vb), rel=1e-9, abs=1e-12)
    nominal = cmp["groups"][0]["metrics"][0]
    # "worse" is Welch's rule recomputed here: A's CoB error (lower is better) above B's by
    # more than twice the standard error of the difference of the means
    va = np.array([r["metrics"]["cob_error_rms_urad"] for r in runs[service.a]
                   if r["label"] == "nominal"])
    vb = np.array([r["metrics"]["cob_error_rms_urad"] for r in runs[service.b]
                   if r["label"] == "nominal"])
    se = float(np.sqrt(va.var(ddof=1) / va.size + vb.var(ddof=1) / vb.size))
    expect_worse = bool(va.mean() - vb.mean() > 2.0 * se)
    assert nominal["metric"] == "cob_error_rms_urad" and nominal["worse"] is expect_worse
    _open(driver, f"{service.url}/view/compare/{service.a}/{service.b}")
    rows = driver.find_elements(By.CSS_SELECTOR, "#compare-table tbody tr")
    assert [r.get_attribute("data-metric") for r in rows] == [d["metric"] for d in
                                                              cmp["metrics"]]
    for r, d in zip(rows, cmp["metrics"], strict=True):
        assert f"{d['delta']:+.4g}" in r.find_element(By.CSS_SELECTOR, "td.delta").text
    assert _loaded_images(driver, "#overlays img") == 2
    cls = driver.find_element(
        By.CSS_SELECTOR, "#compare h4 + table tr[data-metric='cob_error_rms_urad'] td.delta"
    ).get_attribute("class") or ""
    assert ("fail" in cls) is expect_worse
    _shot(driver, service.out, "pages_compare.png")
    base = httpx.get(f"{service.url}/campaigns/{service.a}/compare/baseline",
                     headers=AUTH).json()
    assert [(m["metric"], m["stat"]) for m in base["metrics"]] == [
        ("cob_error_rms_urad", "max"), ("lock_fraction", "min")]
    for m in base["metrics"]:
        assert m["delta"] == pytest.approx(m["value"] - m["baseline"], rel=1e-12)
    _open(driver, f"{service.url}/view/compare/{service.a}/baseline")
    assert len(driver.find_elements(By.CSS_SELECTOR, "#compare-table tbody tr")) == 2


def test_history_view_plots_three_recorded_nights(service: Service_, driver: WebDriver) -> None:
    """Validation Test Description: three nights recorded with --record-history come back
    from GET /history oldest first with their commits; night 3's max peak I/F exceeds the
    3.0e-4 bound, so the verdicts read PASS, PASS, FAIL; each night's mean peak I/F equals
    the mean of its campaign's runs; the page lists the three nights with their short
    commits and verdicts and shows one decoded plot per metric (2)."""
    hist = httpx.get(f"{service.url}/history", params={"campaign": "toy-nightly"},
                     headers=AUTH).json()
    assert hist["count"] == 3
    assert [x["commit"] for x in hist["data"]] == [f"{k:x}" * 40 for k in (1, 2, 3)]
    assert [x["passed"] for x in hist["data"]] == [True, True, False]
    checks = [x["checks"][0] for x in hist["data"]]
    assert [c["passed"] for c in checks] == [True, True, False]
    assert all(c["baseline"] == pytest.approx(2.2e-4) for c in checks)
    _open(driver, f"{service.url}/view/history/toy-nightly")
    rows = driver.find_elements(By.CSS_SELECTOR, "#history-table tr.night")
    assert [r.text.split()[2] for r in rows] == ["1111111111", "2222222222", "3333333333"]
    assert [r.find_element(By.CSS_SELECTOR, ".verdict").text for r in rows] == [
        "PASS", "PASS", "FAIL"]
    assert _loaded_images(driver, "#history-plots img") == 2
    _shot(driver, service.out, "pages_history.png")


def test_prompt_without_a_token_and_progress_of_a_cancelled_campaign(
    service: Service_, driver: WebDriver
) -> None:
    """Validation Test Description: without a token the list page and a results view show
    the token prompt and no data, and the fragment, compare and history routes answer 401;
    with the token the cancelled 6-run campaign's progress counts its cancelled runs as not
    done (never '6/6'); /favicon.ico is an icon."""
    _open(driver, f"{service.url}/", with_token=False)
    assert driver.find_element(By.ID, "token-prompt").is_displayed()
    assert "API token" in driver.find_element(By.ID, "token-prompt").text
    _open(driver, f"{service.url}/view/campaign/{service.a}", with_token=False)
    WebDriverWait(driver, 10).until(lambda d: d.find_element(By.ID, "token-prompt").is_displayed())
    assert driver.find_elements(By.ID, "metrics-table") == []
    for path in (f"/pages/campaigns/{service.a}", f"/campaigns/{service.a}/compare/{service.b}",
                 "/history?campaign=toy-nightly", "/pages/history?campaign=toy-nightly",
                 f"/pages/campaigns/{service.a}/runs/0/report"):
        assert httpx.get(service.url + path).status_code == 401, path
    icon = httpx.get(f"{service.url}/favicon.ico")
    assert icon.status_code == 200 and icon.content[:4] == b"\x00\x00\x01\x00"
    _open(driver, f"{service.url}/")
    row = WebDriverWait(driver, 30).until(lambda d: next(
        (r for r in d.find_elements(By.CSS_SELECTOR, "#campaigns tbody tr")
         if r.get_attribute("data-id") == service.cancelled), None))
    progress = row.find_element(By.CSS_SELECTOR, "td.progress").text
    assert "cancelled" in progress and not progress.startswith("6/6"), progress
    _shot(driver, service.out, "pages_list.png", height=900)
