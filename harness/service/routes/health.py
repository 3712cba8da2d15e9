"""``GET /health``: the service is up and its database answers."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool

from harness.service.deps import StoreDep
from harness.service.schemas import Health

router = APIRouter(prefix="/health", tags=["health"])


@router.get("", response_model=Health)
async def health(store: StoreDep) -> Health:
    await run_in_threadpool(store.list_campaigns, 1)
    return Health(status="ok", database=store.url.split(":", 1)[0])
