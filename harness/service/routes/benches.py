"""``GET /benches``: the configured HIL benches and which campaign holds each."""

from __future__ import annotations

from fastapi import APIRouter
from fastapi.concurrency import run_in_threadpool

from harness.campaigns.benches import bench_states
from harness.service.deps import AuthDep, SettingsDep, StoreDep
from harness.service.schemas import BenchPublic

router = APIRouter(prefix="/benches", tags=["benches"], dependencies=[AuthDep])


@router.get("", response_model=list[BenchPublic])
async def list_benches(store: StoreDep, settings: SettingsDep) -> list[BenchPublic]:
    states = await run_in_threadpool(bench_states, store, settings.benches)
    return [
        BenchPublic(name=s.name, locked_by=s.locked_by, acquired_at=s.acquired_at) for s in states
    ]
