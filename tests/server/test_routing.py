"""The route table matched by shape (`server.core.routing`): every request reaches the route
the full scan would have chosen (on the app's table, and on a table of every kind of route
Starlette has), and the 404s, 405s and redirects stay FastAPI's."""

from __future__ import annotations

import itertools
import re
from typing import Any

import httpx
import pytest
from fastapi import APIRouter, FastAPI
from starlette.requests import Request
from starlette.responses import PlainTextResponse, Response
from starlette.routing import BaseRoute, Host, Match, Mount, Route, WebSocketRoute
from starlette.types import Receive, Scope, Send

import server.core.routing as routing
from server.app import create_app
from server.core.routing import IndexedRouter, index_routes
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


def _scanned(routes: list[BaseRoute], scope: dict[str, Any]) -> tuple[BaseRoute, Any] | None:
    """What FastAPI's own router picks: the first full match, else the first partial."""
    partial = None
    for route in routes:
        match, child = route.matches(scope)
        if match is Match.FULL:
            return route, child
        if match is Match.PARTIAL and partial is None:
            partial = (route, child)
    return partial


def _indexed(router: IndexedRouter, scope: dict[str, Any]) -> tuple[BaseRoute, Any] | None:
    """What the index picks (None: it leaves the request to FastAPI's own router)."""
    candidates = router.candidates_of(scope)
    selected = None if candidates is None else routing._select_route(candidates, scope)
    return None if selected is None else selected[:2]


def _assert_picks_as_the_scan(router: IndexedRouter, scope: dict[str, Any]) -> bool:
    """The index picks what the full scan picks, with the same path parameters; False where
    it leaves the request to the full scan itself."""
    picked = _indexed(router, scope)
    scanned = _scanned(list(router.routes), scope)
    if picked is None and router.candidates_of(scope) is None:
        return False
    assert (picked is None) == (scanned is None), (scope, picked, scanned)
    if picked is not None and scanned is not None:
        assert picked[0] is scanned[0], (scope, picked[0], scanned[0])
        assert picked[1] == scanned[1], scope
    return True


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
    checked = 0
    for path in sorted(_paths(app)):
        for kind, methods in (("http", METHODS), ("websocket", ("GET",))):
            for method in methods:
                checked += _assert_picks_as_the_scan(router, _scope(kind, method, path))
    assert checked > 1500  # (every path has its key: the web's files take any other)


def test_a_request_tries_only_the_route_it_reaches(
    settings: Settings, monkeypatch: pytest.MonkeyPatch
) -> None:
    """The members of a class: the seventh route of its prefix, the first it tries."""
    router = create_app(settings).router
    assert isinstance(router, IndexedRouter)
    tried: list[str] = []
    for route in router.routes:
        matches = route.matches

        def counted(scope: Scope, matches: Any = matches, route: Any = route) -> Any:
            tried.append(getattr(route, "path", "?"))
            return matches(scope)

        monkeypatch.setattr(route, "matches", counted)
    scope = _scope("http", "GET", "/api/classes/1/members")
    picked = _indexed(router, scope)
    assert picked is not None and getattr(picked[0], "path", None) == tried[0]
    assert tried == ["/api/classes/{class_id}/members"]
    tried.clear()
    picked = _indexed(router, _scope("http", "DELETE", "/api/me"))  # the web's files: a 405
    assert picked is not None and tried == [""]


def test_a_changed_table_is_indexed_again(settings: Settings) -> None:
    app = create_app(settings)
    router = app.router
    assert isinstance(router, IndexedRouter)
    scope = _scope("http", "GET", "/api/added")
    before = router.candidates_of(scope)
    assert before is not None and [getattr(route, "path", None) for route in before.all] == [""]

    @app.get("/api/added")
    async def added() -> dict[str, str]:
        return {}

    after = router.candidates_of(scope)
    assert after is not None and [getattr(route, "path", None) for route in after.all] == [
        "",  # the web's files, first in the table's order (they come before the new route)
        "/api/added",
    ]


# a table of every kind of route, in an order where each could shadow another: one that
# takes a whole path, a parameter inside a segment, typed and untyped parameters side by
# side, a route of any method, mounts (one with a parameter), a host, websockets, a route
# whose `matches` is its own, and one that is no Route at all
async def _named(request: Request) -> Response:
    name = getattr(request.scope.get("route"), "name", None) or request.scope["endpoint"].__name__
    return PlainTextResponse(f"{name} {sorted(request.path_params.items())}")


async def _mounted(scope: Scope, receive: Receive, send: Send) -> None:
    await PlainTextResponse(f"mounted {scope['root_path']} {scope['path']}")(scope, receive, send)


class _AnyMethod:
    """An ASGI app as a route's endpoint: a route of every method (its `methods` is None)."""

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        await PlainTextResponse(f"any {scope['method']}")(scope, receive, send)


class _CaseBlind(Route):
    """A route that matches its path in any case: a `matches` of its own."""

    def matches(self, scope: Scope) -> tuple[Match, Scope]:
        return super().matches({**scope, "path": scope["path"].lower()})


class _Prefixed(BaseRoute):
    """Any path under `/odd`, any method: a route that is not one of Starlette's."""

    def matches(self, scope: Scope) -> tuple[Match, Scope]:
        if scope["type"] == "http" and scope["path"].startswith("/odd"):
            return Match.FULL, {"endpoint": _named}
        return Match.NONE, {}

    async def handle(self, scope: Scope, receive: Receive, send: Send) -> None:
        await PlainTextResponse("odd")(scope, receive, send)


def _tricky_routes() -> list[BaseRoute]:
    def route(path: str, name: str, methods: list[str] | None = None) -> Route:
        return Route(path, _named, methods=methods, name=name)

    return [
        route("/files/{rest:path}", "files", ["GET"]),
        route("/files/top", "shadowed"),
        route("/f/{name}.txt", "text", ["GET"]),
        route("/n/{id:int}", "int-post", ["POST"]),
        route("/n/{id:int}", "int", ["GET"]),
        route("/n/{id:float}/x", "float", ["GET"]),
        route("/n/{slug}", "slug", ["GET", "PUT"]),
        route("/u/{id:uuid}", "uuid", ["GET"]),
        Route("/any", _AnyMethod(), name="any"),
        route("/a/b", "ab", ["POST"]),
        route("/a/{x}", "ax", ["GET"]),
        route("/a/{x}/c", "axc", ["DELETE"]),
        route("/a/b/", "ab-slash", ["GET"]),
        _CaseBlind("/Loud/{x}", _named, methods=["GET"], name="loud"),
        _Prefixed(),
        Mount("/static", app=_mounted, name="static"),
        Mount("/m/{tenant}", app=_mounted, name="tenant"),
        Host("example.org", app=_mounted, name="host"),
        WebSocketRoute("/a/{x}", _named, name="ws-ax"),
        WebSocketRoute("/ws", _named, name="ws"),
        route("/", "root", ["GET"]),
        route("/static", "static-itself", ["GET"]),
        route("/a", "a", ["PATCH"]),
    ]


TRICKY_SEGMENTS = (
    "a", "b", "c", "n", "1", "2.5", "x", "files", "top", "f", "v.txt", "static", "m", "t",
    "any", "loud", "Loud", "odd", "oddly", "ws", "u", "0c4a8f6e-3b1d-4e2a-9f57-7d2e1c3b4a5f",
    "", "%20", "\n",
)  # fmt: skip
TRICKY_METHODS = ("GET", "HEAD", "POST", "PUT", "DELETE", "PATCH", "get", "BREW")


def _tricky_paths() -> list[str]:
    """Every path of one or two of `TRICKY_SEGMENTS`, of three of the first ten, more."""
    paths = {"/", "", "//", "/a\n", "/a/b\n", "/files/\n", "/any/", "/static/", "/static"}
    for length, segments in ((1, TRICKY_SEGMENTS), (2, TRICKY_SEGMENTS), (3, TRICKY_SEGMENTS[:10])):
        paths |= {"/" + "/".join(path) for path in itertools.product(segments, repeat=length)}
    paths |= {path + "/more/and/more" for path in sorted(paths)[::10]}
    return sorted(paths)


def _tricky_app(indexed: bool) -> FastAPI:
    app = FastAPI()
    app.router.routes.extend(_tricky_routes())
    if indexed:
        index_routes(app.router)
        assert isinstance(app.router, IndexedRouter)
    return app


def test_every_kind_of_route_is_picked_as_the_full_scan_picks_it(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(routing, "MAX_KEYS", 1_000_000)  # (every path here indexed)
    router = _tricky_app(indexed=True).router
    assert isinstance(router, IndexedRouter)
    known = sum(routing.shape_of(route) is not None for route in router.routes)
    assert known == len(router.routes) - 5  # ({rest:path}, {name}.txt, loud, odd, the host)
    checked = 0
    paths = _tricky_paths()
    for path in paths:
        for method in TRICKY_METHODS:
            checked += _assert_picks_as_the_scan(router, _scope("http", method, path))
        checked += _assert_picks_as_the_scan(router, _scope("websocket", "GET", path))
    # all but a path with a line break, or none at all: FastAPI's own scan
    left = sum("\n" in path or not path for path in paths)
    assert checked == (len(paths) - left) * (len(TRICKY_METHODS) + 1) > 15_000


async def test_every_kind_of_route_answers_as_with_fastapis_router() -> None:
    """Through the app: the route's answer, a 405 with its Allow, a redirect of a slash, a
    404; a websocket to a path with no route of its kind is refused as by FastAPI."""
    answers = []
    for indexed in (True, False):
        app = _tricky_app(indexed)
        async with client_for(app) as client:
            answered = []
            for method, path in itertools.product(
                ("GET", "POST", "PUT", "DELETE"),
                ("/n/7", "/n/7.5/x", "/n/seven", "/a/b", "/a/b/", "/a/z", "/a/z/c", "/a/z/c/",
                 "/a", "/any", "/static/app.js", "/static", "/m/acme/x", "/files/a/b",
                 "/f/v.txt", "/LOUD/1", "/oddity", "/nowhere", "/ws", "/u/x", "/"),
            ):  # fmt: skip
                response: httpx.Response = await client.request(method, path)
                answered.append(
                    (method, path, response.status_code, response.headers.get("allow"),
                     response.headers.get("location"), response.text)
                )  # fmt: skip
        answers.append(answered)
    assert answers[0] == answers[1]
    statuses = {status for _, _, status, *_ in answers[0]}
    assert {200, 307, 404, 405} <= statuses


def test_the_index_stays_bounded_whatever_paths_are_asked(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setattr(routing, "MAX_KEYS", 20)
    router = _tricky_app(indexed=True).router
    assert isinstance(router, IndexedRouter)
    left = 0
    for path in _tricky_paths()[:500]:
        left += not _assert_picks_as_the_scan(router, _scope("http", "GET", path))
    assert len(router._keys) == 20 and left > 100  # (the rest: FastAPI's own scan)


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
