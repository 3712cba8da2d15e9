"""``GET /campaigns/{id}/compare/{other}``: two campaigns side by side — each metric's mean
and run-to-run spread, the delta A − B with its standard error, overall and per case — or,
with ``other = baseline``, the campaign's threshold statistics against its stored baseline.
JSON here; ``GET /pages/campaigns/{id}/compare/{other}`` is the page fragment, with both
campaigns' CoB error and PSD curves overlaid (read back from the runs' telemetry).
"""

from __future__ import annotations

from typing import Annotated, Any

from fastapi import APIRouter, HTTPException
from fastapi import Path as PathParam
from fastapi.concurrency import run_in_threadpool
from fastapi.responses import HTMLResponse

from harness.campaigns.compare import compare_campaigns, compare_with_baseline
from harness.campaigns.result_plots import RunCurves, overlay_pngs, run_curves
from harness.campaigns.schema import Campaign
from harness.campaigns.store import RunView, Store
from harness.campaigns.thresholds import load_baseline
from harness.service.deps import AuthDep, StoreDep
from harness.service.routes import page_html
from harness.service.routes.pages import CampaignId, found

__all__ = ["pages_router", "router"]

Other = Annotated[
    str,
    PathParam(pattern=r"^([0-9a-f-]{36}|baseline)$",
              description="another campaign's id, or 'baseline' for the stored baseline"),
]
MAX_OVERLAY_RUNS = 40

router = APIRouter(prefix="/campaigns", tags=["campaigns"], dependencies=[AuthDep])
pages_router = APIRouter(prefix="/pages", tags=["pages"], dependencies=[AuthDep])


def _compare(store: Store, campaign_id: str, other: str) -> tuple[dict[str, Any], list[Any]]:
    a, runs_a = found(store, campaign_id)
    sets: list[tuple[str, list[RunView]]] = [(f"A: {a.name}", runs_a)]
    if other == "baseline":
        spec = Campaign.model_validate(a.spec).baseline
        try:
            baseline = load_baseline(spec.path) if spec is not None else None
        except ValueError as err:
            raise HTTPException(status_code=409, detail="the stored baseline is not valid"
                                ) from err
        if baseline is None:
            raise HTTPException(status_code=404, detail="Campaign has no stored baseline")
        return compare_with_baseline(a, runs_a, baseline), sets
    b, runs_b = found(store, other)
    sets.append((f"B: {b.name}", runs_b))
    return compare_campaigns(a, runs_a, b, runs_b), sets


@router.get("/{campaign_id}/compare/{other}", response_model=dict[str, Any],
            responses={404: {}, 409: {}})
async def compare(campaign_id: CampaignId, other: Other, store: StoreDep) -> dict[str, Any]:
    """Metric deltas with their run-to-run spread (see harness/campaigns/compare.py)."""
    result, _ = await run_in_threadpool(_compare, store, campaign_id, other)
    return result


def _curves(runs: list[RunView]) -> list[RunCurves]:
    out = []
    for r in runs[:MAX_OVERLAY_RUNS]:
        c = run_curves(r) if r.status == "succeeded" else None
        if c is not None:
            out.append(c)
    return out


def _compare_page(store: Store, campaign_id: str, other: str) -> str:
    result, sets = _compare(store, campaign_id, other)
    curves = [(name, _curves(runs)) for name, runs in sets]
    pngs = overlay_pngs(curves) if any(c for _, c in curves) else {}
    return page_html.compare_fragment(result, pngs)


@pages_router.get("/campaigns/{campaign_id}/compare/{other}", response_class=HTMLResponse,
                  responses={404: {}, 409: {}})
async def compare_page(campaign_id: CampaignId, other: Other, store: StoreDep) -> HTMLResponse:
    return HTMLResponse(await run_in_threadpool(_compare_page, store, campaign_id, other))
