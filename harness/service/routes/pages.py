"""The results pages: ``/view/…`` serves the page shell (no data, no token needed: the
shell asks for the token), ``/pages/…`` the server-rendered fragments it places (behind the
same bearer token as the results routes), and ``/favicon.ico``.

Views: ``/view/campaign/{id}`` (metrics table, run figures, timelines),
``/view/compare/{id}/{other}`` (``other`` a campaign id or ``baseline``) and
``/view/history/{name}``; their fragments are ``/pages/campaigns/{id}``,
``/pages/campaigns/{id}/compare/{other}`` and ``/pages/history?campaign=NAME``.
A run's report is served by ``/pages/campaigns/{id}/runs/{i}/report`` with its figures
embedded, so the browser can open it from a blob without the token in a URL.

Assumptions and limitations: the fragments are rendered in a worker thread (matplotlib and
file reads stay off the event loop).
"""

from __future__ import annotations

import base64
import re
from pathlib import Path
from typing import Annotated

from fastapi import APIRouter, HTTPException
from fastapi import Path as PathParam
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import FileResponse, HTMLResponse

from harness.campaigns.result_plots import run_span, run_timeline
from harness.campaigns.store import CampaignView, RunView, Store
from harness.service.deps import AuthDep, StoreDep
from harness.service.routes import page_html
from harness.service.routes.history import history_for
from harness.service.routes.web import STATIC_DIR, html_page

__all__ = ["CampaignId", "RunIndex", "found", "router", "shell"]

CampaignId = Annotated[str, PathParam(pattern=r"^[0-9a-f-]{36}$", description="campaign id")]
RunIndex = Annotated[int, PathParam(ge=0, le=10**9)]
_FIG_SRC = re.compile(r"src='(fig_[A-Za-z0-9_]{1,64})\.png'")
MAX_REPORT_BYTES = 20_000_000

shell = APIRouter(tags=["web"], include_in_schema=False)
router = APIRouter(prefix="/pages", tags=["pages"], dependencies=[AuthDep])


@shell.get("/view/{rest:path}")
async def view_shell(rest: str) -> HTMLResponse:  # noqa: ARG001 - the script reads the URL
    return html_page("view.html", "comet-hil results")


@shell.get("/favicon.ico")
async def favicon() -> FileResponse:
    return FileResponse(STATIC_DIR / "favicon.ico", media_type="image/x-icon")


def found(store: Store, campaign_id: str) -> tuple[CampaignView, list[RunView]]:
    """The campaign and its runs, or a 404 (called in a worker thread)."""
    view = store.get_campaign(campaign_id)
    if view is None:
        raise HTTPException(status_code=404, detail="Campaign not found")
    return view, store.runs(campaign_id)


def _campaign_page(store: Store, campaign_id: str) -> str:
    view, runs = found(store, campaign_id)
    events = store.events_after(campaign_id, 0, limit=2000)
    shown = runs[: page_html.MAX_TIMELINE_RUNS]
    marks = {r.run_index: run_timeline(r) for r in shown}
    spans = [s for r in shown if (s := run_span(r)) is not None]
    span = (min(a for a, _ in spans), max(b for _, b in spans)) if spans else None
    others = store.list_campaigns(50)
    nights = len(history_for(store).entries(view.name))
    return page_html.campaign_fragment(view, runs, events, marks, others, nights, span)


@router.get("/campaigns/{campaign_id}", response_class=HTMLResponse, responses={404: {}})
async def campaign_page(campaign_id: CampaignId, store: StoreDep) -> HTMLResponse:
    """The campaign's results as an HTML fragment."""
    return HTMLResponse(await run_in_threadpool(_campaign_page, store, campaign_id))


def _inline_report(store: Store, campaign_id: str, run_index: int) -> str:
    _, runs = found(store, campaign_id)
    run = next((r for r in runs if r.run_index == run_index), None)
    path = Path(run.artifacts["report"]) if run and "report" in run.artifacts else None
    if path is None or not path.is_file() or path.stat().st_size > MAX_REPORT_BYTES:
        raise HTTPException(status_code=404, detail="Report not found")
    assert run is not None

    def embed(m: re.Match[str]) -> str:
        # Only figures the run reported as artifacts, next to its report: nothing else is read.
        fig = Path(run.artifacts.get(m.group(1), ""))
        if fig.parent != path.parent or not fig.is_file():
            return m.group(0)
        return f"src='data:image/png;base64,{base64.b64encode(fig.read_bytes()).decode()}'"

    return _FIG_SRC.sub(embed, path.read_text())


@router.get(
    "/campaigns/{campaign_id}/runs/{run_index}/report",
    response_class=HTMLResponse,
    responses={404: {}},
)
async def run_report(campaign_id: CampaignId, run_index: RunIndex, store: StoreDep) -> HTMLResponse:
    """A run's report with its figures embedded (one self-contained page)."""
    return HTMLResponse(await run_in_threadpool(_inline_report, store, campaign_id, run_index))
