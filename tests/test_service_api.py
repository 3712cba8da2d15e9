"""REST API: auth, submit (YAML and JSON), status, SSE, cancel, benches, reports, settings."""

from __future__ import annotations

import json
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from campaign_fixtures import toy_campaign_text
from fastapi.testclient import TestClient
from pydantic import ValidationError
from service_fixtures import AUTH, REPO, TOKEN, YAML, service_settings

from harness.campaigns.schema import parse_campaign_text
from harness.service.app import create_app
from harness.service.settings import Settings, load_settings


@pytest.fixture
def client(tmp_path: Path) -> Iterator[TestClient]:
    with TestClient(create_app(service_settings(tmp_path))) as c:
        yield c


def _wait(client: TestClient, cid: str, statuses: tuple[str, ...], timeout_s: float = 60) -> dict:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        body = client.get(f"/campaigns/{cid}", headers=AUTH).json()
        if body["status"] in statuses:
            return body
        time.sleep(0.1)
    raise AssertionError(f"campaign {cid} still {body['status']} after {timeout_s} s")


def _sse(client: TestClient, cid: str, headers: dict[str, str]) -> list[dict[str, str]]:
    events, cur = [], {}
    with client.stream("GET", f"/campaigns/{cid}/events", headers=headers) as r:
        assert r.status_code == 200
        assert r.headers["content-type"].startswith("text/event-stream")
        for line in r.iter_lines():
            if not line:
                if cur:
                    events.append(cur)
                cur = {}
            elif not line.startswith(":"):
                k, _, v = line.partition(":")
                cur[k] = v.strip()
    return events


def test_auth_is_required_with_exact_details(client: TestClient) -> None:
    """Validation Test Description: submit without a token → 401 'Not authenticated' (and
    a Bearer challenge); with a wrong token → 401 'Invalid token'; reads are protected too;
    /health is open."""
    r = client.post("/campaigns", content=toy_campaign_text(), headers={"Content-Type":
                                                                           "application/x-yaml"})
    assert r.status_code == 401 and r.json() == {"detail": "Not authenticated"}
    assert r.headers["www-authenticate"] == "Bearer"
    r = client.post("/campaigns", content=toy_campaign_text(),
                    headers={**YAML, "Authorization": "Bearer wrong-token"})
    assert r.status_code == 401 and r.json() == {"detail": "Invalid token"}
    assert client.get("/campaigns").status_code == 401
    assert client.get("/benches").status_code == 401
    assert client.get("/health").json() == {"status": "ok", "database": "sqlite"}


def test_submit_watch_sse_and_report(client: TestClient) -> None:
    """Validation Test Description: an authenticated YAML submit → 202 with id and a
    Location header; the SSE stream lists one 'run' event per run (4) with increasing ids
    and ends with 'end'; reconnecting with Last-Event-ID replays only later events; the
    status shows 4 succeeded runs with metrics, and report, plots and artifacts are served."""
    r = client.post("/campaigns", content=toy_campaign_text(), headers=YAML)
    assert r.status_code == 202, r.text
    cid = r.json()["id"]
    assert r.headers["location"] == f"/campaigns/{cid}" and r.json()["n_runs"] == 4
    events = _sse(client, cid, AUTH)
    runs = [json.loads(e["data"]) for e in events if e.get("event") == "run"]
    assert sorted(e["run_index"] for e in runs) == [0, 1, 2, 3]
    ids = [int(e["id"]) for e in events if "id" in e]
    assert ids == sorted(ids)
    assert events[-1]["event"] == "end"
    replay = _sse(client, cid, {**AUTH, "Last-Event-ID": str(ids[2])})
    assert [int(e["id"]) for e in replay if "id" in e] == ids[3:]
    body = _wait(client, cid, ("completed",))
    assert body["progress"] == {"n_runs": 4, "finished": 4, "counts": {"succeeded": 4},
                                "fraction": 1.0}
    assert all(run["metrics"]["peak_i_over_f"] > 0 for run in body["runs"])
    assert client.get(f"/campaigns/{cid}/report", headers=AUTH).text.startswith("<!doctype html>")
    [plot, *_] = client.get(f"/campaigns/{cid}/plots", headers=AUTH).json()
    png = client.get(f"/campaigns/{cid}/plots/{plot}", headers=AUTH)
    assert png.content[:8] == b"\x89PNG\r\n\x1a\n"
    art = client.get(f"/campaigns/{cid}/runs/0/artifacts/i_over_f", headers=AUTH)
    assert art.status_code == 200 and art.content[:6] == b"\x93NUMPY"
    listed = client.get("/campaigns", headers=AUTH).json()
    assert listed["count"] == 1 and listed["data"][0]["id"] == cid


def test_json_submit_errors_and_cancel(client: TestClient) -> None:
    """Validation Test Description: a JSON submit of the same campaign is accepted; a
    malformed YAML campaign → 422 naming the line and key; an unknown runner → 422; cancel
    of a campaign of 1 s runs → 202 and it ends 'cancelled' within 5 s; cancelling again
    → 409; an unknown id → 404 'Campaign not found'."""
    data = parse_campaign_text(toy_campaign_text(
        grid="{comet.activity: [0.1, 0.2, 0.3, 0.4, 0.5, 0.6]}", seeds=3)).model_dump(mode="json")
    data["vary"]["grid"]["knobs.sleep_s"] = [1.0]
    r = client.post("/campaigns", json=data, headers=AUTH)
    assert r.status_code == 202, r.text
    cid = r.json()["id"]
    bad = toy_campaign_text().replace("seeds: 2", "seeds: -1")
    r = client.post("/campaigns", content=bad, headers=YAML)
    assert r.status_code == 422
    [problem] = r.json()["detail"]
    assert (problem["line"], problem["key"]) == (6, "monte_carlo.seeds")
    other = toy_campaign_text().replace("campaign_toy_runner:run_spec", "os:getcwd")
    r = client.post("/campaigns", content=other, headers=YAML)
    assert r.status_code == 422 and r.json()["detail"][0]["key"] == "runner"
    _wait(client, cid, ("running",))
    t0 = time.monotonic()
    r = client.post(f"/campaigns/{cid}/cancel", headers=AUTH)
    assert r.status_code == 202
    body = _wait(client, cid, ("cancelled",), timeout_s=5)
    assert time.monotonic() - t0 < 5 and body["progress"]["counts"].get("cancelled", 0) >= 9
    r = client.post(f"/campaigns/{cid}/cancel", headers=AUTH)
    assert r.status_code == 409 and r.json() == {"detail": "Campaign is already cancelled"}
    missing = "00000000-0000-0000-0000-000000000000"
    r = client.get(f"/campaigns/{missing}", headers=AUTH)
    assert r.status_code == 404 and r.json() == {"detail": "Campaign not found"}


def test_reacquisition_campaign_is_accepted_with_the_default_runners(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Validation Test Description: with the service's default allowed runners (nothing
    configured), the shipped campaigns/reacquisition.yaml — runner
    harness.campaigns.reacquisition:run_kick_pair — is admitted: 202 with its 8 kicks × 3
    times × 3 seeds = 72 runs, stored as queued with that runner; a runner outside the
    defaults is still a 422 on 'runner'. (Admission only: the runs are not started here;
    tests/test_reacquisition_campaign.py runs the run function.)"""
    settings = Settings(
        environment="test", api_token=TOKEN, database_url=f"sqlite:///{tmp_path / 'svc.db'}",
        data_dir=tmp_path / "data", campaigns_dir=REPO / "campaigns",
    )
    text = (REPO / "campaigns" / "reacquisition.yaml").read_text()
    with TestClient(create_app(settings)) as c:
        submitted: list[str] = []
        monkeypatch.setattr(c.app.state.manager, "submit", submitted.append)
        r = c.post("/campaigns", content=text, headers=YAML)
        assert r.status_code == 202, r.text
        assert r.json()["n_runs"] == 72 and submitted == [r.json()["id"]]
        stored = c.app.state.store.get_campaign(r.json()["id"])
        assert stored.status == "queued"
        assert stored.spec["runner"] == "harness.campaigns.reacquisition:run_kick_pair"
        other = text.replace("harness.campaigns.reacquisition:run_kick_pair", "os:getcwd")
        r = c.post("/campaigns", content=other, headers=YAML)
        assert r.status_code == 422 and r.json()["detail"][0]["key"] == "runner"


def test_second_hil_campaign_on_a_busy_bench_is_refused(client: TestClient) -> None:
    """Validation Test Description: a HIL campaign takes bench-a (shown by GET /benches);
    a second one on bench-a → 409 naming the holder; bench-b stays free."""
    hil = toy_campaign_text(seeds=1, extra="mode: hil\nbench: bench-a\n")
    hil = hil.replace("comet.activity: [0.5, 1.0]", "comet.activity: [0.5], knobs.sleep_s: [2.0]")
    first = client.post("/campaigns", content=hil, headers=YAML).json()["id"]
    r = client.post("/campaigns", content=hil, headers=YAML)
    assert r.status_code == 409
    assert r.json() == {"detail": f"bench 'bench-a' is busy: campaign {first} holds it"}
    benches = {b["name"]: b["locked_by"] for b in client.get("/benches", headers=AUTH).json()}
    assert benches == {"bench-a": first, "bench-b": None}


def test_settings_refuse_default_secret_outside_development(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Validation Test Description: the default token is refused in production and
    accepted in development; the token is read from COMET_HIL_API_TOKEN and never appears
    in the settings' repr."""
    with pytest.raises(ValidationError, match="development default"):
        Settings(environment="production")
    assert Settings(environment="development").environment == "development"
    monkeypatch.setenv("COMET_HIL_API_TOKEN", TOKEN)
    s = load_settings(None, database_url=f"sqlite:///{tmp_path}/x.db")
    assert s.api_token.get_secret_value() == TOKEN and TOKEN not in repr(s)


def test_openapi_document_is_typed(client: TestClient) -> None:
    """Validation Test Description: the OpenAPI document names the Campaign request schema
    for POST /campaigns (JSON and YAML) and typed responses for status and list."""
    doc = client.get("/openapi.json").json()
    body = doc["paths"]["/campaigns"]["post"]["requestBody"]["content"]
    assert body["application/json"]["schema"] == {"$ref": "#/components/schemas/Campaign"}
    assert "application/x-yaml" in body
    assert {"Campaign", "CampaignPublic", "CampaignsPublic", "Threshold"} <= set(
        doc["components"]["schemas"])
    get = doc["paths"]["/campaigns/{campaign_id}"]["get"]["responses"]["200"]
    assert get["content"]["application/json"]["schema"]["$ref"].endswith("CampaignPublic")
