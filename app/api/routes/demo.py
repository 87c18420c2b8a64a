"""The demo page: GET / serves ``app/static/index.html`` and ``/static/`` its assets (ES modules, CSS
and the bundled example pairs). Plain files, no templating and no build step; nothing is fetched from
outside, so the page works offline."""

from __future__ import annotations

from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse
from fastapi.staticfiles import StaticFiles

STATIC_DIR = Path(__file__).resolve().parents[2] / "static"

# Not in the OpenAPI document: the page is a client of the API, not part of its contract.
router = APIRouter(include_in_schema=False)


@router.get("/", response_class=FileResponse)
async def demo_page() -> FileResponse:
    # no-cache: the page revalidates (ETag) on every load, so a new release is never half-cached.
    return FileResponse(STATIC_DIR / "index.html", media_type="text/html", headers={"Cache-Control": "no-cache"})


# check_dir=False: the directory is looked up per request, not at import (nothing touches the disk here).
router.mount("/static", StaticFiles(directory=STATIC_DIR, check_dir=False), name="static")
