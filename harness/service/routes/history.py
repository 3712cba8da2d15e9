"""``GET /history?campaign=NAME``: a campaign's recorded nights (metrics with the commit each
ran on, checks against thresholds and baseline) as JSON; ``GET /history/names`` the names
that have a history; ``GET /pages/history?campaign=NAME`` the page fragment, with each
metric plotted night by night against its threshold and baseline.

Nights are recorded by ``comet-hil campaign … --record-history`` (harness/campaigns/history.py).
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, Query
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse

from harness.campaigns.history import HistoryEntry, HistoryStore
from harness.campaigns.result_plots import history_png
from harness.campaigns.store import Store
from harness.service.deps import AuthDep, StoreDep
from harness.service.routes import page_html

__all__ = ["history_for", "pages_router", "router"]

CampaignName = Annotated[
    str, Query(pattern=r"^[A-Za-z0-9_.+-]{1,64}$", description="the campaign's name")
]
Limit = Annotated[int, Query(ge=1, le=3650, description="the last N nights")]

router = APIRouter(prefix="/history", tags=["history"], dependencies=[AuthDep])
pages_router = APIRouter(prefix="/pages", tags=["pages"], dependencies=[AuthDep])

_histories: dict[int, HistoryStore] = {}


def history_for(store: Store) -> HistoryStore:
    """The history table of ``store``'s database (created on first use, then cached)."""
    h = _histories.get(id(store))
    if h is None or h._store is not store:  # noqa: SLF001 - an id can be reused
        h = _histories[id(store)] = HistoryStore(store)
    return h


@router.get("", response_model=dict[str, Any])
async def history(store: StoreDep, campaign: CampaignName, limit: Limit = 365) -> dict[str, Any]:
    """Every recorded night of ``campaign``, oldest first."""
    entries = await run_in_threadpool(lambda: history_for(store).entries(campaign, limit))
    return {"campaign": campaign, "count": len(entries),
            "data": [x.as_dict() for x in entries]}


@router.get("/names", response_model=list[dict[str, Any]])
async def history_names(store: StoreDep) -> list[dict[str, Any]]:
    names = await run_in_threadpool(lambda: history_for(store).names())
    return [{"campaign": n, "count": c} for n, c in names]


def metric_pngs(entries: list[HistoryEntry]) -> dict[str, bytes]:
    """One plot per metric recorded on any night (nights labelled date + short commit)."""
    nights = [f"{x.finished_at:%m-%d %H:%M} {x.commit[:7]}" for x in entries]
    metrics = list(dict.fromkeys(m for x in entries for m in x.metrics))
    out = {}
    for m in metrics:
        stats = [x.metrics.get(m, {}) for x in entries]
        unit = next((s["unit"] for s in stats if s.get("unit")), "")
        checks = [next((c for c in x.checks if c["metric"] == m), None) for x in entries]
        out[m] = history_png(nights, stats, m, unit, checks)
    return out


def _history_page(store: Store, campaign: str, limit: int) -> str:
    entries = history_for(store).entries(campaign, limit)
    return page_html.history_fragment(campaign, entries, metric_pngs(entries))


@pages_router.get("/history", response_class=HTMLResponse)
async def history_page(store: StoreDep, campaign: CampaignName, limit: Limit = 60) -> HTMLResponse:
    return HTMLResponse(await run_in_threadpool(_history_page, store, campaign, limit))
