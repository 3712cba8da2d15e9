"""``/campaigns``: submit (YAML or JSON) → 202, list, status with per-run metrics, progress
as Server-Sent Events (resumable with ``Last-Event-ID``), cancel, report, plots, artifacts."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Annotated, Any

from fastapi import APIRouter, Depends, Header, HTTPException, Query, Request, status
from fastapi import Path as PathParam
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, JSONResponse
from fastapi.sse import EventSourceResponse, ServerSentEvent

from harness.campaigns.benches import BenchBusyError
from harness.campaigns.store import FINISHED_CAMPAIGN, CampaignView
from harness.service.deps import AuthDep, ManagerDep, ParsePoolDep, SettingsDep, StoreDep
from harness.service.schemas import (
    CampaignAccepted,
    CampaignPublic,
    CampaignsPublic,
    CampaignSummary,
)
from harness.service.submission import JSON_TYPES, YAML_TYPES, excerpt, parse_submission
from renderer.config_yaml import ConfigError

router = APIRouter(prefix="/campaigns", tags=["campaigns"], dependencies=[AuthDep])

CampaignId = Annotated[str, PathParam(pattern=r"^[0-9a-f-]{36}$", description="campaign id")]
_SSE_POLL_S = 0.25

_SUBMIT_BODY: dict[str, Any] = {
    "requestBody": {
        "required": True,
        "content": {
            "application/json": {"schema": {"$ref": "#/components/schemas/Campaign"}},
            "application/x-yaml": {"schema": {"type": "string"}},
        },
    }
}


_MAX_PROBLEMS = 50


def _config_error(err: ConfigError) -> HTTPException:
    """A 422 listing at most 50 problems, each message a short excerpt (never the input)."""
    detail: list[dict[str, Any]] = [
        {"line": line, "key": excerpt(key, 200), "msg": excerpt(msg)}
        for line, key, msg in err.problems[:_MAX_PROBLEMS]
    ]
    if len(err.problems) > _MAX_PROBLEMS:
        more = len(err.problems) - _MAX_PROBLEMS
        detail.append({"line": None, "key": "", "msg": f"… and {more} more problems"})
    return HTTPException(status_code=status.HTTP_422_UNPROCESSABLE_CONTENT, detail=detail)


async def _read_body(request: Request, limit: int) -> bytes:
    """The body, refused (413) as soon as it passes ``limit`` bytes: never buffered whole."""
    declared = request.headers.get("content-length", "")
    if declared.isdigit() and int(declared) > limit:
        raise HTTPException(status_code=413, detail=f"body over {limit} bytes")
    chunks, size = [], 0
    async for chunk in request.stream():
        size += len(chunk)
        if size > limit:
            raise HTTPException(status_code=413, detail=f"body over {limit} bytes")
        chunks.append(chunk)
    return b"".join(chunks)


async def _found(store: StoreDep, campaign_id: str) -> CampaignView:
    view = await run_in_threadpool(store.get_campaign, campaign_id)
    if view is None:
        raise HTTPException(status_code=404, detail="Campaign not found")
    return view


async def _existing(campaign_id: CampaignId, store: StoreDep) -> CampaignView:
    return await _found(store, campaign_id)


# A dependency runs before the response starts: a 404 must not be raised from inside a stream.
ExistingCampaign = Annotated[CampaignView, Depends(_existing)]


@router.post(
    "",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=CampaignAccepted,
    openapi_extra=_SUBMIT_BODY,
    responses={401: {}, 409: {}, 413: {}, 415: {}, 422: {}, 503: {}},
)
async def submit_campaign(
    request: Request,
    store: StoreDep,
    manager: ManagerDep,
    settings: SettingsDep,
    parse_pool: ParsePoolDep,
) -> JSONResponse:
    ctype = request.headers.get("content-type", "").split(";")[0].strip().lower()
    if ctype not in (*JSON_TYPES, *YAML_TYPES):
        raise HTTPException(
            status_code=415,
            detail=f"expected application/json or application/x-yaml, got {excerpt(ctype, 100)!r}",
        )
    body = await _read_body(request, settings.max_body_bytes)
    # Parse, validate and admit off the event loop, one submission at a time (a dedicated
    # thread: parses never pile up competing for the GIL with the loop), under a time limit.
    fut = parse_pool.submit(parse_submission, body, ctype, settings)
    try:
        campaign, text = await asyncio.wait_for(
            asyncio.wrap_future(fut), timeout=settings.parse_timeout_s
        )
    except TimeoutError as err:
        if fut.cancel():  # never started: the parser was busy with earlier submissions
            raise HTTPException(
                status_code=503, detail="the parser is busy with other submissions; retry later"
            ) from err
        raise HTTPException(
            status_code=422,
            detail=f"parsing and validating took longer than {settings.parse_timeout_s} s",
        ) from err
    except ConfigError as err:
        raise _config_error(err) from err
    queued = await run_in_threadpool(store.unfinished_campaigns)
    if len(queued) >= settings.max_queued_campaigns:
        raise HTTPException(
            status_code=503,
            detail=f"{len(queued)} campaigns are queued or running (limit "
            f"{settings.max_queued_campaigns}); retry later",
        )
    engine = manager.engine
    try:
        campaign_id = await run_in_threadpool(
            engine.create, campaign, text, settings.campaigns_dir, "<request>"
        )
    except ConfigError as err:
        raise _config_error(err) from err
    except BenchBusyError as err:
        raise HTTPException(status_code=409, detail=str(err)) from err
    manager.submit(campaign_id)
    location = f"/campaigns/{campaign_id}"
    accepted = CampaignAccepted(
        id=campaign_id, status="queued", n_runs=campaign.n_runs(), location=location
    )
    return JSONResponse(accepted.model_dump(), status_code=202, headers={"Location": location})


@router.get("", response_model=CampaignsPublic)
async def list_campaigns(
    store: StoreDep,
    limit: Annotated[int, Query(ge=1, le=500)] = 100,
    offset: Annotated[int, Query(ge=0, le=10**9)] = 0,
) -> CampaignsPublic:
    views = await run_in_threadpool(store.list_campaigns, limit, offset)
    return CampaignsPublic(data=[CampaignSummary.from_view(v) for v in views], count=len(views))


@router.get("/{campaign_id}", response_model=CampaignPublic, responses={404: {}})
async def get_campaign(campaign_id: CampaignId, store: StoreDep) -> CampaignPublic:
    view = await _found(store, campaign_id)
    runs = await run_in_threadpool(store.runs, campaign_id)
    return CampaignPublic.from_views(view, runs)


@router.get("/{campaign_id}/events", response_class=EventSourceResponse, responses={404: {}})
async def campaign_events(
    campaign_id: CampaignId,
    store: StoreDep,
    _campaign: ExistingCampaign,
    last_event_id: Annotated[str | None, Header(pattern=r"^\d{1,18}$")] = None,
    after: Annotated[int, Query(ge=0, le=10**18)] = 0,
) -> AsyncIterator[ServerSentEvent]:
    """Every status and run event after ``Last-Event-ID`` (or ``after``), then ``end``."""
    cursor = int(last_event_id) if last_event_id is not None else after
    while True:
        events = await run_in_threadpool(store.events_after, campaign_id, cursor)
        for e in events:
            cursor = e.id
            yield ServerSentEvent(id=str(e.id), event=e.kind, data=e.data)
        if not events:
            view = await run_in_threadpool(store.get_campaign, campaign_id)
            if view is None or view.status in FINISHED_CAMPAIGN:
                if not await run_in_threadpool(store.events_after, campaign_id, cursor):
                    final = getattr(view, "status", None)
                    yield ServerSentEvent(event="end", data={"status": final})
                    return
            await asyncio.sleep(_SSE_POLL_S)


@router.post(
    "/{campaign_id}/cancel",
    status_code=status.HTTP_202_ACCEPTED,
    response_model=CampaignSummary,
    responses={404: {}, 409: {}},
)
async def cancel_campaign(
    campaign_id: CampaignId, store: StoreDep, manager: ManagerDep
) -> CampaignSummary:
    view = await _found(store, campaign_id)
    if view.status in FINISHED_CAMPAIGN:
        raise HTTPException(status_code=409, detail=f"Campaign is already {view.status}")
    await run_in_threadpool(manager.cancel, campaign_id)
    return CampaignSummary.from_view(await _found(store, campaign_id))


def _report_file(view: CampaignView, key: str) -> Path:
    path = (view.report or {}).get(key)
    if not path or not Path(path).is_file():
        raise HTTPException(status_code=404, detail="Report not available yet")
    return Path(path)


@router.get("/{campaign_id}/report", response_class=FileResponse, responses={404: {}})
async def campaign_report(campaign_id: CampaignId, store: StoreDep) -> FileResponse:
    """The self-contained HTML report (plots embedded)."""
    view = await _found(store, campaign_id)
    return FileResponse(_report_file(view, "html"), media_type="text/html")


@router.get("/{campaign_id}/report.json", response_class=FileResponse, responses={404: {}})
async def campaign_report_json(campaign_id: CampaignId, store: StoreDep) -> FileResponse:
    view = await _found(store, campaign_id)
    return FileResponse(_report_file(view, "json"), media_type="application/json")


@router.get("/{campaign_id}/plots", response_model=list[str], responses={404: {}})
async def campaign_plots(campaign_id: CampaignId, store: StoreDep) -> list[str]:
    view = await _found(store, campaign_id)
    return sorted((view.report or {}).get("plots", {}))


@router.get(
    "/{campaign_id}/plots/{name}",
    response_class=FileResponse,
    responses={404: {}, 200: {"content": {"image/png": {}}}},
)
async def campaign_plot(
    campaign_id: CampaignId,
    name: Annotated[str, PathParam(max_length=300)],
    store: StoreDep,
) -> FileResponse:
    view = await _found(store, campaign_id)
    path = (view.report or {}).get("plots", {}).get(name)
    if path is None or not Path(path).is_file():
        raise HTTPException(status_code=404, detail="Plot not found")
    return FileResponse(path, media_type="image/png")


@router.get(
    "/{campaign_id}/runs/{run_index}/artifacts/{name}",
    response_class=FileResponse,
    responses={404: {}},
)
async def run_artifact(
    campaign_id: CampaignId,
    run_index: Annotated[int, PathParam(ge=0, le=10**9)],
    name: Annotated[str, PathParam(max_length=300)],
    store: StoreDep,
) -> FileResponse:
    """A file a run reported as an artifact (only those: no path is taken from the URL)."""
    await _found(store, campaign_id)
    runs = await run_in_threadpool(store.runs, campaign_id)
    path = next((r.artifacts.get(name) for r in runs if r.run_index == run_index), None)
    if path is None or not Path(path).is_file():
        raise HTTPException(status_code=404, detail="Artifact not found")
    return FileResponse(path, filename=Path(path).name)
