"""The busiest reads answered straight from the caches, before routing.

FastAPI's machinery for one request (routing, dependencies, parameter validation, its
exception and telemetry layers) costs more than a cached answer: measured in process, about
three quarters of a cached mission list (see bench/api.py). For a few exact paths, a
`FastRead` answers a GET from the caches alone, as its route would without waiting (an entry
past its lifetime is served while a read refreshes it), or returns None when they cannot: no
credential, a credential or an answer the caches do not hold, or any query but a plain one.
Then the request goes on to its route, which authenticates, validates and reads as always,
and answers everything the shortcut passed on, errors included. So the shortcut serves only
what its route would have served from the same caches, in the same form (the tests compare
the two byte for byte).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass

from starlette.requests import Request
from starlette.routing import BaseRoute
from starlette.types import ASGIApp, Receive, Scope, Send

from server.core.metrics import Metrics

JSON = b"application/json"


@dataclass(frozen=True)
class FastRead:
    route: BaseRoute  # the route it stands in for: metrics count the request under it
    answer: Callable[[Request], bytes | None]  # a JSON body, or None to pass it on


class FastReadsMiddleware:
    """Pure ASGI; inside `MetricsMiddleware`, so that these requests are counted as well."""

    def __init__(self, app: ASGIApp, reads: Mapping[str, FastRead], metrics: Metrics) -> None:
        self.app = app
        self.reads = dict(reads)
        self.metrics = metrics

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        read = self._read_for(scope)
        body = None if read is None else read.answer(Request(scope, receive))
        if read is None or body is None:
            await self.app(scope, receive, send)
            return
        scope["route"] = read.route
        self.metrics.fast_reads.labels(scope["path"]).inc()
        # what the route's `Response(body, media_type="application/json")` sends
        headers = [(b"content-length", str(len(body)).encode()), (b"content-type", JSON)]
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": body})

    def _read_for(self, scope: Scope) -> FastRead | None:
        # served under a root path (behind a proxy), paths are matched within it: the
        # routes do that, so those requests go to them
        if scope["type"] != "http" or scope["method"] != "GET" or scope.get("root_path"):
            return None
        return self.reads.get(scope["path"])
