"""The phone page (clients/web/) at `/`: the same files that also open straight from disk."""

from __future__ import annotations

import importlib.resources
from pathlib import Path

from fastapi import APIRouter
from fastapi.responses import FileResponse, PlainTextResponse, Response


def web_dir() -> Path:
    """The page's folder: package data `ionet.web` in a wheel, clients/web/ in a checkout."""
    try:
        index = importlib.resources.files("ionet.web").joinpath("index.html")
    except ModuleNotFoundError:  # a source checkout run from service/ (PYTHONPATH)
        return Path(__file__).resolve().parents[3] / "clients" / "web"
    with importlib.resources.as_file(index) as path:  # wheels install unpacked
        return path.parent


WEB = web_dir()
ASSETS = {
    "motion.js",
    "link.js",
    "watch.js",
    "replay.js",
    "rate.js",
    "uncertainty.js",
    "track.js",
    "download.js",
    "app.js",
    "fixes.js",
}

router = APIRouter(include_in_schema=False)


def _file(name: str) -> Response:
    path = WEB / name
    if not path.is_file():  # an install without the page's files
        return PlainTextResponse(f"the phone page is not installed ({path} missing)", 404)
    # no-cache: a phone that reloads gets the page that matches the running service.
    return FileResponse(path, headers={"Cache-Control": "no-cache"})


@router.get("/")
async def index() -> Response:
    return _file("index.html")


def _asset(name: str) -> None:
    async def serve() -> Response:
        return _file(name)

    router.add_api_route(f"/{name}", serve, methods=["GET"])


for _name in sorted(ASSETS):
    _asset(_name)
