"""The route table matched by prefix (`server.core.routing`): every request reaches the route
the full scan would have chosen, and the 404s and 405s stay FastAPI's."""

from __future__ import annotations

import re
from typing import Any

import httpx
from fastapi import APIRouter, FastAPI
from starlette.routing import BaseRoute, Match

from server.app import create_app
from server.core.routing import IndexedRouter, path_key
from server.core.settings import Settings
from tests.server.conftest import client_for

METHODS = ("GET", "HEAD", "POST", "PATCH", "DELETE", "PUT")
ODD_PATHS = ("/", "/index.html", "/api", "/api/", "/api/nope", "/api/me/", "/healthz/", "/x/y/z")


def _scope(kind: str, method: str, path: str) -> dict[str, Any]:
    return {
        "type": kind,
        "method": method,
        "path": path,
        "root_path": "",
        "headers": [],
        "query_string": b"",
    }


def _scanned(routes: list[BaseRoute], scope: dict[str, Any]) -> BaseRoute | None:
    """The route FastAPI's own router picks: the first full match, else the first partial."""
    partial = None
    for route in routes:
        match, _ = route.matches(scope)
        if match is Match.FULL:
            return route
        if match is Match.PARTIAL and partial is None:
            partial = route
    return partial


def _paths(app: FastAPI) -> set[str]:
    paths = set(ODD_PATHS)
    for route in app.router.routes:
        path = getattr(route, "path", "")
        for value in ("1", "abc"):
            filled = re.sub(r"\{[^}]+\}", value, path) or "/"
            paths |= {filled, filled + "/", filled + "/more"}
    return paths


def test_each_request_reaches_the_route_the_full_scan_picks(settings: Settings) -> None:
    app = create_app(settings)
    router = app.router
    assert isinstance(router, IndexedRouter)
    routes = list(router.routes)
    checked = 0
    for path in sorted(_paths(app)):
        for kind, methods in (("http", METHODS), ("websocket", ("GET",))):
            for method in methods:
                scope = _scope(kind, method, path)
                candidates = router._candidates(path_key(path))
                if candidates is None:  # (FastAPI's own router answers it)
                    continue
                assert _scanned(candidates, scope) is _scanned(routes, scope), (kind, method, path)
                checked += 1
    assert checked > 500  # (most paths have an index entry: the API's own)


def test_a_changed_table_is_indexed_again(settings: Settings) -> None:
    app = create_app(settings)
    router = app.router
    assert isinstance(router, IndexedRouter)
    before = router._candidates("/api/me")
    assert before is not None and router._candidates("/api/added") is None

    @app.get("/api/added")
    async def added() -> dict[str, str]:
        return {}

    after = router._candidates("/api/added")
    assert after is not None and [getattr(route, "path", None) for route in after] == [
        "",  # the web's files, first in the table's order (they come before the new route)
        "/api/added",
    ]


async def _answers(app: FastAPI) -> list[tuple[int, str, str, bytes]]:
    async with client_for(app) as client:
        answers = []
        for method, path in [
            ("GET", "/healthz"),
            ("DELETE", "/api/me"),  # a 405, with the methods that path takes
            ("PUT", "/api/runs/1/messages"),
            ("GET", "/api/nope"),  # a 404
            ("GET", "/api/missions/"),  # the web's files have it, and answer a 404
            ("GET", "/api/missions/abc"),  # a 401: the credential is checked first
            ("GET", "/api/me"),  # a 401, after routing and its dependencies
        ]:
            response: httpx.Response = await client.request(method, path)
            answers.append(
                (
                    response.status_code,
                    response.headers.get("allow", ""),
                    response.headers.get("location", ""),
                    response.content,
                )
            )
        return answers


async def test_the_answers_match_fastapis_own_router(app: FastAPI) -> None:
    indexed = await _answers(app)
    app.router.__class__ = APIRouter  # the same app, the full scan
    app.router.middleware_stack = app.router.app
    assert not isinstance(app.router, IndexedRouter)
    assert await _answers(app) == indexed
    assert [status for status, *_ in indexed] == [200, 405, 405, 404, 404, 401, 401]
    assert indexed[1][1] == "GET, HEAD"  # (the 405 names what /api/me takes)
