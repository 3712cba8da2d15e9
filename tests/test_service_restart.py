"""The service killed with SIGKILL mid-campaign and restarted: nothing finished is lost."""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

import httpx
import pytest
from campaign_fixtures import DATA_DIR, pg_url, toy_campaign_text  # noqa: F401
from service_fixtures import AUTH, YAML, free_port, start_service


@pytest.mark.slow
def test_sigkill_mid_campaign_then_restart_completes(tmp_path: Path) -> None:
    """Validation Test Description: a real uvicorn service runs 12 runs of 0.4 s; after ≥ 3
    runs finished, the service's whole process group gets SIGKILL. A restarted service
    resumes the campaign: it completes with 12 succeeded runs, every run finished before
    the kill keeps its exact metrics and finish time, and none of them ran a second time
    (each appears once in the runner's execution log)."""
    log = tmp_path / "executions.log"
    scenario = (DATA_DIR / "toy_scenario.yaml").read_text()
    scenario = scenario.replace("log_path: null", f"log_path: {log}")
    scenario = scenario.replace("sleep_s: 0.0", "sleep_s: 0.4")
    (tmp_path / "toy_scenario.yaml").write_text(scenario)
    db = f"sqlite:///{tmp_path / 'svc.db'}"
    port = free_port()
    base = f"http://127.0.0.1:{port}"
    proc = start_service(tmp_path, db, port, campaigns_dir=tmp_path)
    try:
        text = toy_campaign_text(grid="{comet.activity: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]}")
        r = httpx.post(f"{base}/campaigns", content=text, headers=YAML, timeout=10)
        assert r.status_code == 202, r.text
        cid = r.json()["id"]
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            body = httpx.get(f"{base}/campaigns/{cid}", headers=AUTH, timeout=10).json()
            if body["progress"]["counts"].get("succeeded", 0) >= 3:
                break
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=10)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    before = {run["run_index"]: run for run in body["runs"] if run["status"] == "succeeded"}
    assert 3 <= len(before) < 12
    proc = start_service(tmp_path, db, port, campaigns_dir=tmp_path)
    try:
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline:
            after = httpx.get(f"{base}/campaigns/{cid}", headers=AUTH, timeout=10).json()
            if after["status"] == "completed":
                break
            time.sleep(0.2)
        assert after["status"] == "completed", after["status"]
        assert after["progress"]["counts"] == {"succeeded": 12}
        runs = {run["run_index"]: run for run in after["runs"]}
        for i, run in before.items():
            assert runs[i]["metrics"] == run["metrics"]
            assert runs[i]["finished_at"] == run["finished_at"]
        executed = [int(x) for x in log.read_text().split()]
        for i in before:
            assert executed.count(i) == 1
        assert set(executed) == set(range(12))
    finally:
        os.killpg(proc.pid, signal.SIGTERM)
        proc.wait(timeout=20)
