"""The results pages' routers (issue #23) in one call for the app: comparisons, nightly
history, the rendered fragments (all behind the bearer token) and the page shell."""

from __future__ import annotations

from fastapi import FastAPI

from harness.service.routes import compare, history, pages

__all__ = ["include_results_routers"]


def include_results_routers(app: FastAPI) -> None:
    for router in (compare.router, compare.pages_router, history.router,
                   history.pages_router, pages.router, pages.shell):
        app.include_router(router)
