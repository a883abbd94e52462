"""The app's route table, matched by path prefix: a request tries the routes that could match
its path, in the table's order, instead of every route in turn.

FastAPI's router tries each route's pattern until one matches: a request to `/api/users`
tried some thirty patterns first (a tenth of a small read's time). `IndexedRouter` keeps,
for each path's first two segments that a route names (`/api/runs`, `/api/me`, `/healthz`),
the routes whose fixed prefix is compatible with them, in the table's order, and matches
only those. What it selects is what the full scan selects (the first full match, else the
first partial one: a route whose path matches but not its method, for the 405), since no
route left out could match. A path whose segments no route names (the web's files, a 404,
a slash to redirect) goes through FastAPI's own router, untouched; so does a table that
changed since the index was built.
"""

from __future__ import annotations

from typing import Any

from fastapi import APIRouter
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


def path_key(path: str) -> str:
    """A path's first two segments (`/api/runs/7/messages`: `/api/runs`), or all of a path
    that has fewer: any path with this key equals it or starts with it and a slash."""
    first = path.find("/", 1)
    if first == -1:
        return path
    second = path.find("/", first + 1)
    return path if second == -1 else path[:second]


def fixed_prefix(route: BaseRoute) -> str:
    """What every path `route` matches starts with ("" when that is not known: any path)."""
    if isinstance(route, Mount):  # (its pattern is its path, a slash, then anything)
        return (route.path + "/").split("{", 1)[0]
    if isinstance(route, Route | WebSocketRoute):  # (FastAPI's APIRoute and its websockets)
        return route.path.split("{", 1)[0]
    return ""


def may_match(prefix: str, key: str) -> bool:
    """Whether a path with `key` (`path_key`) may start with `prefix`: that path is the key
    itself or the key, a slash and more."""
    return key.startswith(prefix) or prefix.startswith(key + "/")


class IndexedRouter(APIRouter):
    """FastAPI's router, trying only the routes that could match a path (see the module).
    The app's router becomes one with `index_routes`."""

    _indexed: list[BaseRoute] | None = None  # the table the index was built from
    _index: dict[str, list[BaseRoute]]

    def _candidates(self, key: str) -> list[BaseRoute] | None:
        if self._indexed != self.routes:  # (built on first use, again after a change)
            self._build_index()
        return self._index.get(key)

    def _build_index(self) -> None:
        routes = list(self.routes)
        prefixes = [fixed_prefix(route) for route in routes]
        keys = {path_key(prefix) for prefix in prefixes if prefix}
        self._index = {
            key: [r for r, prefix in zip(routes, prefixes, strict=True) if may_match(prefix, key)]
            for key in keys
        }
        self._indexed = routes

    async def app(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] not in ("http", "websocket"):
            await super().app(scope, receive, send)
            return
        candidates = self._candidates(path_key(get_route_path(scope)))
        selected: tuple[BaseRoute, Scope] | None = None
        for route in candidates or ():
            match, child_scope = route.matches(scope)
            if match is Match.FULL:
                selected = (route, child_scope)
                break
            if match is Match.PARTIAL and selected is None:
                selected = (route, child_scope)
        if selected is None:  # a 404, a redirect, a path no route names: FastAPI's own way
            await super().app(scope, receive, send)
            return
        await self._select(scope, receive, send, *selected)

    async def _select(
        self, scope: Scope, receive: Receive, send: Send, route: BaseRoute, child: Scope
    ) -> None:
        """What FastAPI's router does with the route it selected."""
        _apply_router_form_limits(scope, self.form_limits)
        if "router" not in scope:
            scope["router"] = self
        _update_scope(scope, child)
        path: Any = getattr(route, "path_format", None)
        _route_selected(scope=scope, path=path, mount=isinstance(route, Mount))
        await route.handle(scope, receive, send)


def index_routes(router: APIRouter) -> None:
    """Make the app's `router` match by prefix (`IndexedRouter`: the same router, its class
    only changed; FastAPI builds its own router and takes no other class). A router with
    middleware of its own (none here) is left as it is."""
    plain = getattr(router.middleware_stack, "__func__", None) is APIRouter.app
    if INDEXABLE and type(router) is APIRouter and plain:
        router.__class__ = IndexedRouter
        router.middleware_stack = router.app  # (what the router calls: its `app`, bound)
