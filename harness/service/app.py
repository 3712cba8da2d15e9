"""The FastAPI application: store, engine and campaign manager live for the app's lifespan.

On startup the manager resumes every campaign left queued or running (after a crash or a
restart); on shutdown it interrupts the running ones, which the next start resumes.

Assumptions and limitations: one service process per database (see the engine's notes).
"""

from __future__ import annotations

import logging
from collections.abc import AsyncIterator
from concurrent.futures import ThreadPoolExecutor
from contextlib import asynccontextmanager
from typing import Any

from fastapi import FastAPI
from fastapi.openapi.utils import get_openapi
from fastapi.staticfiles import StaticFiles

from harness.campaigns.engine import CampaignEngine, CampaignManager
from harness.campaigns.schema import Campaign
from harness.campaigns.store import Store
from harness.service.executors import ConfiguredExecutors
from harness.service.routes import benches, campaigns, health, web
from harness.service.routes.results import include_results_routers
from harness.service.settings import Settings, load_settings

__all__ = ["create_app"]

log = logging.getLogger(__name__)


def create_app(settings: Settings | None = None) -> FastAPI:
    settings = settings or load_settings()

    @asynccontextmanager
    async def lifespan(app: FastAPI) -> AsyncIterator[None]:
        store = Store(settings.database_url)
        engine = CampaignEngine(
            store,
            settings.data_dir,
            executor_factory=ConfiguredExecutors(settings),
            allowed_runners=frozenset(settings.allowed_runners),
        )
        manager = CampaignManager(
            engine, settings.max_concurrent_campaigns, settings.shutdown_grace_s
        )
        app.state.settings, app.state.store, app.state.manager = settings, store, manager
        # One parser thread: submissions are parsed one at a time, off the event loop.
        app.state.parse_pool = ThreadPoolExecutor(max_workers=1, thread_name_prefix="parse")
        resumed = manager.resume_unfinished()
        if resumed:
            log.info("resuming %d unfinished campaigns", len(resumed))
        try:
            yield
        finally:
            app.state.parse_pool.shutdown(wait=False, cancel_futures=True)
            manager.shutdown()
            store.close()

    app = FastAPI(
        title="comet-hil",
        summary="Campaigns of closed-loop comet fly-by runs: submit, watch, cancel, read results.",
        version="0.1.0",
        lifespan=lifespan,
    )
    app.include_router(health.router)
    app.include_router(campaigns.router)
    app.include_router(benches.router)
    app.include_router(web.router)
    include_results_routers(app)  # metrics tables, compare, nightly history, favicon
    app.mount("/static", StaticFiles(directory=web.STATIC_DIR), name="static")

    def openapi() -> dict[str, Any]:
        if app.openapi_schema is None:
            schema = get_openapi(
                title=app.title, version=app.version, routes=app.routes, summary=app.summary
            )
            ref = "#/components/schemas/{model}"
            campaign_schema = Campaign.model_json_schema(ref_template=ref)
            defs = campaign_schema.pop("$defs", {})
            components = schema.setdefault("components", {}).setdefault("schemas", {})
            components.update(defs)
            components["Campaign"] = campaign_schema
            app.openapi_schema = schema
        return app.openapi_schema

    app.openapi = openapi  # type: ignore[method-assign]
    return app
