"""The web page: static HTML + JS listing campaigns, live progress, plots and the report."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import HTMLResponse

STATIC_DIR = Path(__file__).resolve().parent.parent / "static"
router = APIRouter(tags=["web"], include_in_schema=False)


def html_page(name: str, title: str) -> HTMLResponse:
    """The page ``static/<name>`` (its body) after the head every page shares
    (``static/head.html``: charset, icon, style sheet), titled ``title``."""
    head = (STATIC_DIR / "head.html").read_text(encoding="utf-8").replace("{title}", title)
    return HTMLResponse(head + (STATIC_DIR / name).read_text(encoding="utf-8"))


@router.get("/")
async def index() -> HTMLResponse:
    return html_page("index.html", "comet-hil campaigns")
