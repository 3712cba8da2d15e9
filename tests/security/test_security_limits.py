"""Executors and resources are the server's: Ray address and executor kind from settings,
limits on image size, workers, run time and runs, configured benches only; cancel of a
queued campaign; progress of a cancelled campaign; settings that never print the token."""

from __future__ import annotations

import socket
import time
from pathlib import Path

import pytest
from campaign_fixtures import DATA_DIR
from fastapi.testclient import TestClient
from security_fixtures import AUTH, YAML, campaign, make_settings, service

import harness.campaigns.executors as executors
from harness.campaigns.engine import CampaignEngine
from harness.campaigns.schema import parse_campaign_text
from harness.campaigns.store import Store
from harness.service.cli import serve_main
from harness.service.settings import ExecutorSetting, Settings


def _keys(r) -> list[str]:  # noqa: ANN001
    assert r.status_code == 422, r.text
    return [p["key"] for p in r.json()["detail"]]


def _wait(client: TestClient, cid: str, statuses: tuple[str, ...], timeout_s: float = 60
          ) -> dict:
    deadline = time.monotonic() + timeout_s
    while True:
        body = client.get(f"/campaigns/{cid}", headers=AUTH).json()
        if body["status"] in statuses or time.monotonic() > deadline:
            return body
        time.sleep(0.05)


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])  # closed again when the block ends


@pytest.mark.parametrize(
    "extra, key",
    [
        ("executor: {kind: ray, address: 'evil.example:6379'}\n", "executor.address"),
        ("executor: {name: not-configured}\n", "executor.name"),
        ("executor: {workers: 256}\n", "executor.workers"),
        ("executor: {run_timeout_s: 1.0e9}\n", "executor.run_timeout_s"),
        ("mode: hil\nbench: not-a-configured-bench\n", "bench"),
    ],
)
def test_client_cannot_choose_executor_resources_or_bench(tmp_path: Path, extra: str, key: str
                                                         ) -> None:
    """Validation Test Description: a client-chosen Ray address, an unconfigured executor
    name, 256 workers (max_workers 4), a run time-out over max_run_timeout_s and an
    unconfigured bench → 422 naming the key; no bench is locked (old code: all accepted,
    the bench locked)."""
    with service(tmp_path) as client:
        assert key in _keys(client.post("/campaigns", content=campaign(extra=extra),
                                        headers=YAML))
        assert [b["name"] for b in client.get("/benches", headers=AUTH).json()] == ["bench-a"]


@pytest.mark.parametrize(
    "grid, scenario_line, key",
    [
        ("{camera.size_px: [100000]}", None, "vary.grid.camera.size_px"),
        ("{comet.activity: [1.0]}", "render:\n  size_px: 300000\n", "scenario"),
    ],
)
def test_image_size_is_bounded(tmp_path: Path, grid: str, scenario_line: str | None, key: str
                               ) -> None:
    """Validation Test Description: size_px over max_size_px (2048) in an override or in
    the scenario file → 422 naming the key (old code: accepted; a worker tried 74.5 GiB)."""
    settings = make_settings(tmp_path)
    if scenario_line:
        path = settings.campaigns_dir / "toy_scenario.yaml"
        path.write_text(path.read_text() + scenario_line)
    with service(tmp_path) as client:
        r = client.post("/campaigns", content=campaign(grid=grid), headers=YAML)
        assert key in _keys(r) and "max_size_px" in r.text


def test_runs_per_campaign_are_bounded(tmp_path: Path) -> None:
    """Validation Test Description: 12 runs with max_runs_per_campaign = 10 → 422 naming
    ``vary`` and the setting."""
    with service(tmp_path, max_runs_per_campaign=10) as client:
        r = client.post("/campaigns", content=campaign(
            grid="{comet.activity: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]}"), headers=YAML)
        assert _keys(r) == ["vary"] and "max_runs_per_campaign" in r.text


def test_default_run_timeout_and_executor_are_stored(tmp_path: Path) -> None:
    """Validation Test Description: a campaign naming no executor and no run time-out is
    stored with the service's default executor name and default_run_timeout_s (old code:
    no time-out at all)."""
    with service(tmp_path, default_run_timeout_s=120.0) as client:
        r = client.post("/campaigns", content=campaign(), headers=YAML)
        assert r.status_code == 202, r.text
        spec = client.get(f"/campaigns/{r.json()['id']}", headers=AUTH).json()["spec"]
        assert spec["executor"]["name"] == "local" and spec["executor"]["run_timeout_s"] == 120.0


def test_unreachable_ray_cluster_fails_the_campaign_with_a_clear_error(tmp_path: Path) -> None:
    """Validation Test Description: a configured Ray executor whose address does not answer
    fails the campaign (status failed, error naming the cluster and the connect time-out)
    instead of hanging it (old code: hung > 12 min, cancel had no effect)."""
    address = f"127.0.0.1:{_closed_port()}"
    execs = {"local": ExecutorSetting(),
             "cluster": ExecutorSetting(kind="ray", address=address, connect_timeout_s=1.0)}
    with service(tmp_path, executors=execs) as client:
        r = client.post("/campaigns", content=campaign(extra="executor: {name: cluster}\n"),
                        headers=YAML)
        assert r.status_code == 202, r.text
        body = _wait(client, r.json()["id"], ("failed", "completed"))
        assert body["status"] == "failed"
        assert "cannot reach the Ray cluster" in body["error"] and address in body["error"]


def test_one_ray_cluster_per_process(monkeypatch: pytest.MonkeyPatch) -> None:
    """Validation Test Description: settings with two Ray executors on different addresses
    are refused; a process joined to one cluster refuses to "join" another (old code: the
    second address was silently ignored)."""
    with pytest.raises(ValueError, match="same address"):
        Settings(environment="test", api_token="x" * 12, executors={
            "a": ExecutorSetting(kind="ray", address="10.0.0.1:6379"),
            "b": ExecutorSetting(kind="ray", address="10.0.0.2:6379")}, default_executor="a")
    monkeypatch.setattr(executors, "_ray_joined", ["10.0.0.1:6379"])
    with pytest.raises(executors.ExecutorConnectError, match="cannot also join"):
        executors.join_ray("10.0.0.2:6379", 1.0)


def test_cancelling_a_queued_campaign_cancels_it_at_once(tmp_path: Path) -> None:
    """Validation Test Description: with one campaign slot busy (runs of 2 s), a second,
    queued campaign is 'cancelled' in the cancel response itself, and its runs are
    cancelled (old code: it stayed 'queued' until the slot freed)."""
    slow = campaign(grid="{knobs.sleep_s: [2.0]}", seeds=2)
    with service(tmp_path, max_concurrent_campaigns=1) as client:
        first = client.post("/campaigns", content=slow, headers=YAML).json()["id"]
        second = client.post("/campaigns", content=slow, headers=YAML).json()["id"]
        _wait(client, first, ("running",))
        r = client.post(f"/campaigns/{second}/cancel", headers=AUTH)
        assert r.status_code == 202 and r.json()["status"] == "cancelled"
        assert r.json()["progress"]["counts"] == {"cancelled": 2}
        assert client.get(f"/campaigns/{first}", headers=AUTH).json()["status"] == "running"


def test_cancelled_campaign_progress_counts_only_runs_that_ran(tmp_path: Path) -> None:
    """Validation Test Description: a campaign of 8 runs of 1 s on 2 workers cancelled
    after its first result reports finished < 8 and fraction < 1, equal to the runs that
    succeeded or failed (old code: fraction 1.0 and '8/8')."""
    text = campaign(grid="{knobs.sleep_s: [1.0], comet.activity: [0.1, 0.2, 0.3, 0.4]}")
    with service(tmp_path) as client:
        cid = client.post("/campaigns", content=text, headers=YAML).json()["id"]
        deadline = time.monotonic() + 60
        while client.get(f"/campaigns/{cid}", headers=AUTH).json()["progress"]["counts"].get(
                "succeeded", 0) < 1 and time.monotonic() < deadline:
            time.sleep(0.05)
        client.post(f"/campaigns/{cid}/cancel", headers=AUTH)
        body = _wait(client, cid, ("cancelled",))
        p = body["progress"]
        ran = p["counts"].get("succeeded", 0) + p["counts"].get("failed", 0)
        assert body["status"] == "cancelled" and p["finished"] == ran < 8
        assert p["fraction"] == pytest.approx(ran / 8)


def test_resumed_run_never_shares_a_folder_with_an_old_attempt(tmp_path: Path) -> None:
    """Validation Test Description: a run left 'running' by a dead engine, whose folder the
    old attempt created (a file planted in it), is re-run into a fresh ``.retry1`` folder;
    the old folder is untouched (old code: the resumed run wrote into the same folder)."""
    st = Store(f"sqlite:///{tmp_path / 's.db'}")
    engine = CampaignEngine(st, tmp_path / "out")
    text = campaign(seeds=1)
    cid = engine.create(parse_campaign_text(text), text, DATA_DIR)
    old = Path(st.runs(cid)[0].out_dir)
    old.mkdir(parents=True)
    (old / "stale").write_text("an old attempt is still writing here")
    st.mark_running(cid, [0])
    assert engine.run(cid) == "completed"
    runs = st.runs(cid)
    assert runs[0].out_dir == f"{old}.retry1" and Path(runs[0].artifacts["i_over_f"]).parent == (
        Path(f"{old}.retry1"))
    assert sorted(p.name for p in old.iterdir()) == ["stale"]
    assert Path(runs[1].out_dir).name == "run_00001"
    st.close()


@pytest.mark.parametrize("token", [" " * 12, "\t\n" * 6, "  padded-token-value  "])
def test_whitespace_tokens_are_refused(token: str) -> None:
    """Validation Test Description: a token of white space only, or with leading/trailing
    white space, is refused at start-up (old code: a 12-space token was accepted)."""
    with pytest.raises(ValueError, match="white space"):
        Settings(environment="test", api_token=token)


def test_startup_error_does_not_print_the_token(tmp_path: Path, monkeypatch: pytest.MonkeyPatch,
                                                capsys: pytest.CaptureFixture[str]) -> None:
    """Validation Test Description: ``comet-hil serve`` with an invalid setting (a 5-char
    token) exits 2 with an error naming the rule, and the token's text is nowhere in its
    output (old code: pydantic's message quoted the whole input, token included)."""
    monkeypatch.setenv("COMET_HIL_API_TOKEN", "Zq9xW")
    monkeypatch.setenv("COMET_HIL_ENVIRONMENT", "test")
    assert serve_main(["--db", f"sqlite:///{tmp_path / 'x.db'}"]) == 2
    out = capsys.readouterr()
    assert "at least 8 characters" in out.err and "Zq9xW" not in out.err + out.out
