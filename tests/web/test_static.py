"""`mount_web`: the pages served with their security and caching headers, behind the API."""

from __future__ import annotations

import re
from collections.abc import AsyncIterator
from pathlib import Path

import httpx
import pytest
from fastapi import FastAPI
from starlette.types import Message

from server.web import CONTENT_SECURITY_POLICY, DEFAULT_WEB_DIR, WebFiles, mount_web


def client_of(app: FastAPI) -> httpx.AsyncClient:
    return httpx.AsyncClient(transport=httpx.ASGITransport(app=app), base_url="http://testserver")


@pytest.fixture
async def client() -> AsyncIterator[httpx.AsyncClient]:
    app = FastAPI()

    @app.get("/api/ping")
    async def ping() -> dict[str, str]:
        return {"pong": "yes"}

    assert mount_web(app)
    async with client_of(app) as http:
        yield http


async def test_the_page_is_served_at_the_root_with_a_strict_policy(
    client: httpx.AsyncClient,
) -> None:
    page = await client.get("/")
    assert page.status_code == 200
    assert page.headers["content-type"].startswith("text/html")
    assert '<script type="module" src="/js/app.js">' in page.text
    policy = page.headers["content-security-policy"]
    assert policy == CONTENT_SECURITY_POLICY
    for part in ["default-src 'self'", "connect-src 'self' ws: wss:", "img-src 'self' data: blob:"]:
        assert part in policy.split("; ")
    assert page.headers["x-content-type-options"] == "nosniff"


async def test_modules_are_javascript_and_revalidated_on_every_load(
    client: httpx.AsyncClient,
) -> None:
    module = await client.get("/js/app.js")
    assert module.status_code == 200
    assert module.headers["content-type"].split(";")[0] in {
        "text/javascript",
        "application/javascript",
    }
    assert module.headers["cache-control"] == "no-cache"
    # unchanged since: a cheap 304
    again = await client.get("/js/app.js", headers={"If-None-Match": module.headers["etag"]})
    assert again.status_code == 304


async def test_the_api_wins_and_unknown_paths_answer_json(client: httpx.AsyncClient) -> None:
    assert (await client.get("/api/ping")).json() == {"pong": "yes"}
    missing = await client.get("/api/not-there")
    assert missing.status_code == 404
    assert missing.json() == {"detail": "Not Found"}


async def test_a_websocket_to_no_route_is_refused() -> None:
    sent: list[Message] = []

    async def receive() -> Message:
        return {"type": "websocket.connect"}

    async def send(message: Message) -> None:
        sent.append(message)

    scope = {"type": "websocket", "path": "/ws/nowhere", "headers": [], "query_string": b""}
    await WebFiles(directory=DEFAULT_WEB_DIR, html=True)(scope, receive, send)
    assert sent == [{"type": "websocket.close", "code": 1008}]


def test_every_module_the_page_imports_is_there() -> None:
    """A module named in an import but missing would break the page only in a browser."""
    for module in DEFAULT_WEB_DIR.rglob("*.js"):
        text = module.read_text()
        for target in re.findall(r"""(?:from|import\()\s*["'](\.{1,2}/[^"']+)["']""", text):
            assert (module.parent / target).resolve().is_file(), f"{module}: {target}"


async def test_a_missing_front_end_leaves_the_api_serving(tmp_path: Path) -> None:
    app = FastAPI()
    assert not mount_web(app, tmp_path / "nothing-here")
    async with client_of(app) as http:
        assert (await http.get("/")).status_code == 404
