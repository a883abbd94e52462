"""Serves the browser front end (`web/`: plain ES modules, no build step) at `/`.

Mounted after every API route, so `/api/...`, `/ws/...`, `/healthz` and `/metrics` win; what is
left falls through to the files. The pages get a Content-Security-Policy that allows nothing
but this origin (scripts, styles, fetches and the run websocket), plus `data:`/`blob:` pictures
for camera frames; the API's own pages (`/api/docs`) keep their defaults.
"""

from __future__ import annotations

import logging
from pathlib import Path

from fastapi import FastAPI
from starlette.responses import Response
from starlette.staticfiles import StaticFiles
from starlette.types import Receive, Scope, Send

log = logging.getLogger(__name__)

# the repository's `web/` folder: beside the `server` package (an editable install keeps it)
DEFAULT_WEB_DIR = Path(__file__).resolve().parent.parent / "web"

CONTENT_SECURITY_POLICY = "; ".join(
    [
        "default-src 'self'",
        "connect-src 'self' ws: wss:",
        "img-src 'self' data: blob:",
        "object-src 'none'",
        "base-uri 'self'",
        "form-action 'self'",
        "frame-ancestors 'none'",
    ]
)

WEB_HEADERS = {
    "Content-Security-Policy": CONTENT_SECURITY_POLICY,
    # development-friendly: always revalidate (the ETag makes that a cheap 304), so an edited
    # module shows up on the next reload and a stale one never mixes with a new one
    "Cache-Control": "no-cache",
    "X-Content-Type-Options": "nosniff",
    "Referrer-Policy": "same-origin",
}


class WebFiles(StaticFiles):
    """StaticFiles that adds the page headers above to every file it serves."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] == "websocket":
            # a websocket to a path no route serves: refuse the handshake (403), quietly
            await send({"type": "websocket.close", "code": 1008})
            return
        await super().__call__(scope, receive, send)

    async def get_response(self, path: str, scope: Scope) -> Response:
        response = await super().get_response(path, scope)
        response.headers.update(WEB_HEADERS)
        return response


def mount_web(app: FastAPI, directory: Path | None = None) -> bool:
    """Serve `directory` (default: the repository's `web/`) at `/`, `index.html` for `/`.

    Call it after the API routes are added. Returns False (and logs) when the folder is
    missing, e.g. in an installation without the front end: the API still works.
    """
    web_dir = directory or DEFAULT_WEB_DIR
    if not (web_dir / "index.html").is_file():
        log.warning("no web front end at %s: serving the API only", web_dir)
        return False
    app.mount("/", WebFiles(directory=web_dir, html=True), name="web")
    return True
