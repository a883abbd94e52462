"""The app's route table, matched by shape: a request tries the routes whose path could be
its path, in the table's order, instead of every route in turn.

FastAPI's router tries each route's pattern until one matches: a request to `/api/users`
tried some thirty patterns first (a tenth of a small read's time); even among the routes
under its path's first two segments, one to a class's members tried six. `IndexedRouter`
knows each route's shape (`shape_of`): its path's segments, each a literal (`api`,
`members`) or any one segment (a `{class_id}`), and for a mount, that more segments follow.
A request's path, its segments each kept where some route names it and made a wildcard where
none does, is the key of the routes that may match it (`Candidates`), worked out the first
time that key is seen and kept. Of those it tries first the ones that take its method: the
first of them to match is what the full scan selects (a route that does not take the method
matches at best partly, and loses to any full match); only when none does are all of them
tried for the first partial match (a route whose path matches, not its method: a 405). No
route left out could match, so what it selects is what the full scan selects. A route of a
shape it does not know (another kind of route, a parameter of a convertor that may span
segments, `{name}.txt`) is a candidate of every path, tried where the table has it. The
route it selects is handed the request as FastAPI's router hands it.

What it finds no route for (a 404, a slash to redirect), and a path with a line break in it
(a pattern's `$` matches before one), goes through FastAPI's own router, untouched; so does a
table that changed since the index was built, and every path past `MAX_KEYS` distinct keys
(the index stays bounded, whatever paths are asked for).
"""

from __future__ import annotations

import re
from dataclasses import dataclass
from typing import Any

from fastapi import APIRouter
from fastapi.routing import APIRoute, APIWebSocketRoute
from starlette.convertors import (
    FloatConvertor,
    IntegerConvertor,
    StringConvertor,
    UUIDConvertor,
)
from starlette.routing import BaseRoute, Match, Mount, Route, WebSocketRoute
from starlette.types import Receive, Scope, Send

try:  # how FastAPI's router hands a request to the route it selected (see `_select`)
    from fastapi.routing import _apply_router_form_limits, _update_scope
    from fastapi.telemetry._api import _route_selected
    from starlette._utils import get_route_path  # (the path every route matches)
except ImportError:  # another FastAPI: its own router, one route after another
    INDEXABLE = False
else:
    INDEXABLE = True

MAX_KEYS = 4096  # distinct keys (`IndexedRouter._key`) indexed; past them, the full scan
# convertors whose pattern never matches a slash: their parameter is one whole segment
ONE_SEGMENT = (StringConvertor, IntegerConvertor, FloatConvertor, UUIDConvertor)
PARAMETER = re.compile(r"\{([a-zA-Z_][a-zA-Z0-9_]*)\}")
# the routes whose `matches` is Starlette's own (a subclass may change it): their shape holds
HTTP_ROUTES = (Route, APIRoute)
WEBSOCKET_ROUTES = (WebSocketRoute, APIWebSocketRoute)
# the `handle`s that, for a route that matched fully, call its `app` and do nothing else
# (Route's checks the method, which a full match takes; APIRoute's looks for a context
# FastAPI's router sets only for an included router's routes, which this router never tries)
PLAIN_HANDLES = {
    Route.handle,
    APIRoute.handle,
    WebSocketRoute.handle,
    APIWebSocketRoute.handle,
    Mount.handle,
}
TELEMETRY_KEY = "fastapi.telemetry"  # (in the scope of a request FastAPI's telemetry traces)
MATCHES = {
    Route.matches,
    APIRoute.matches,
    WebSocketRoute.matches,
    APIWebSocketRoute.matches,
    Mount.matches,
}


@dataclass(frozen=True, slots=True)
class Shape:
    """What every path a route matches is like: its segments (split at each slash), each a
    literal or None (any one segment: a parameter), and whether more may follow (a mount's
    path, then a slash and anything)."""

    segments: tuple[str | None, ...]
    more: bool
    scopes: frozenset[str]  # the scope types it matches ("http", "websocket")

    def may_match(self, scope_type: str, segments: tuple[str | None, ...]) -> bool:
        """Whether a path whose segments are `segments` (None: one no route names) may be
        one this route matches, in a scope of `scope_type`."""
        if scope_type not in self.scopes:
            return False
        length = len(self.segments)  # (a mount's path: then at least one more segment)
        if len(segments) < length or (len(segments) > length) is not self.more:
            return False
        return all(
            own is None or own == theirs
            for own, theirs in zip(self.segments, segments, strict=False)
        )


def shape_of(route: BaseRoute) -> Shape | None:
    """`route`'s shape, or None when it is not known (the route may match any path)."""
    if type(route).matches not in MATCHES:
        return None
    if isinstance(route, Mount):
        # (its pattern: its path, a slash, anything; its format ends "/{path}" for that)
        prefix = route.path_format.removesuffix("/{path}")
        if prefix == route.path_format:
            return None
        segments = _segments(prefix + "/", route.param_convertors)
        if segments is None:
            return None
        return Shape(segments[:-1], True, frozenset({"http", "websocket"}))
    if isinstance(route, HTTP_ROUTES):
        scopes = frozenset({"http"})
    elif isinstance(route, WEBSOCKET_ROUTES):
        scopes = frozenset({"websocket"})
    else:
        return None
    segments = _segments(route.path_format, route.param_convertors)
    return None if segments is None else Shape(segments, False, scopes)


def _segments(path_format: str, convertors: dict[str, Any]) -> tuple[str | None, ...] | None:
    """A route's path format (`/api/classes/{class_id}`) as its segments, a parameter's as
    None; None when one has a parameter that is not all of it, or may hold a slash."""
    if not path_format.startswith("/"):
        return None
    segments: list[str | None] = []
    for segment in path_format.split("/"):
        if "{" not in segment and "}" not in segment:
            segments.append(segment)
            continue
        parameter = PARAMETER.fullmatch(segment)
        if parameter is None or type(convertors.get(parameter[1])) not in ONE_SEGMENT:
            return None
        segments.append(None)
    return tuple(segments)


def _takes(route: BaseRoute, method: str | None) -> bool:
    """Whether `route` may match a request of `method` fully (None: a websocket's, or one
    no route names): a route of Starlette's whose methods do not have it matches partly."""
    if not isinstance(route, Route) or type(route).matches not in MATCHES:
        return True
    return not route.methods or method in route.methods


@dataclass(frozen=True, slots=True)
class Candidates:
    """The routes that may match the paths of one key, in the table's order: `full`, those
    that may match fully (that take the method), and `all` of them."""

    full: tuple[BaseRoute, ...]
    all: tuple[BaseRoute, ...]


class IndexedRouter(APIRouter):
    """FastAPI's router, trying only the routes that could match a path (see the module).
    The app's router becomes one with `index_routes`."""

    _indexed: list[BaseRoute] | None = None  # the table the index was built from
    _shapes: list[tuple[BaseRoute, Shape | None]]
    _literals: frozenset[str]  # every literal segment of a shape
    _methods: frozenset[str]  # every method a route names
    _keys: dict[tuple[Any, ...], Candidates]

    def _build_index(self) -> None:
        routes = list(self.routes)
        self._shapes = [(route, shape_of(route)) for route in routes]
        self._literals = frozenset(
            segment
            for _, shape in self._shapes
            if shape is not None
            for segment in shape.segments
            if segment is not None
        )
        self._methods = frozenset(
            method for route in routes for method in getattr(route, "methods", None) or ()
        )
        self._keys = {}
        self._indexed = routes

    def _key(self, scope: Scope, path: str) -> tuple[Any, ...]:
        """What of a request the routes that may match it depend on: its scope's type, its
        method where a route names it, and its path's segments where a route names them."""
        literals = self._literals
        segments = tuple([s if s in literals else None for s in path.split("/")])
        method = scope.get("method") if scope["type"] == "http" else None
        return scope["type"], method if method in self._methods else None, segments

    def _candidates(self, key: tuple[Any, ...]) -> Candidates:
        scope_type, method, segments = key
        routes = tuple(
            route
            for route, shape in self._shapes
            if shape is None or shape.may_match(scope_type, segments)
        )
        return Candidates(tuple(r for r in routes if _takes(r, method)), routes)

    def candidates_of(self, scope: Scope) -> Candidates | None:
        """The routes that may match the request of `scope`; None for FastAPI's own router."""
        if self._indexed != self.routes:  # (built on first use, again after a change)
            self._build_index()
        path = get_route_path(scope)
        if not path.startswith("/") or "\n" in path:
            return None
        key = self._key(scope, path)
        candidates = self._keys.get(key)
        if candidates is None:
            if len(self._keys) >= MAX_KEYS:
                return None
            candidates = self._keys[key] = self._candidates(key)
        return candidates

    async def app(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await super().app(scope, receive, send)
            return
        candidates = self.candidates_of(scope)
        selected = None if candidates is None else _select_route(candidates, scope)
        if selected is None:  # a 404, a redirect, a path not indexed: FastAPI's own way
            await super().app(scope, receive, send)
            return
        await self._select(scope, receive, send, *selected)

    async def _select(
        self, scope: Scope, receive: Receive, send: Send, route: BaseRoute, child: Scope, full: bool
    ) -> None:
        """What FastAPI's router does with the route it selected (less what has nothing to
        do: form limits where the router sets none, telemetry where it does not trace)."""
        if self.form_limits:
            _apply_router_form_limits(scope, self.form_limits)
        if "router" not in scope:
            scope["router"] = self
        _update_scope(scope, child)
        if TELEMETRY_KEY in scope:
            path: Any = getattr(route, "path_format", None)
            _route_selected(scope=scope, path=path, mount=isinstance(route, Mount))
        if full and type(route).handle in PLAIN_HANDLES:
            plain: Any = route  # (each of those routes has its `app`)
            await plain.app(scope, receive, send)  # (what its `handle` does, fully matched)
        else:
            await route.handle(scope, receive, send)


def _select_route(candidates: Candidates, scope: Scope) -> tuple[BaseRoute, Scope, bool] | None:
    """What the full scan selects of `candidates`: the first full match, else the first
    partial one; and whether it matched fully."""
    for route in candidates.full:
        match, child_scope = route.matches(scope)
        if match is Match.FULL:
            return route, child_scope, True
    for route in candidates.all:
        match, child_scope = route.matches(scope)
        if match is Match.PARTIAL:
            return route, child_scope, False
    return None


def index_routes(router: APIRouter) -> None:
    """Make the app's `router` match by shape (`IndexedRouter`: the same router, its class
    only changed; FastAPI builds its own router and takes no other class). A router with
    middleware of its own (none here) is left as it is."""
    plain = getattr(router.middleware_stack, "__func__", None) is APIRouter.app
    if INDEXABLE and type(router) is APIRouter and plain:
        router.__class__ = IndexedRouter
        router.middleware_stack = router.app  # (what the router calls: its `app`, bound)
