"""Prometheus metrics of one app (its own registry, so several apps can live in one process).

Each request is counted by `MetricsMiddleware` in three of prometheus_client's values (its
count, its latency's sum and bucket), each a float behind a lock of its own: three locks a
request, a fifth of `/healthz`'s time in process. The app counts its requests on its event
loop's thread alone, so the middleware gives the children it counts in (and only those) a
value without the lock (`Tally`); what `/metrics` renders is prometheus_client's own
rendering of the same children, the same to the byte. A prometheus_client whose children
are not as `_unlocked` expects (another version, or its multiprocess mode) keeps its locks.
"""

from __future__ import annotations

import time
from bisect import bisect_left
from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

from fastapi import Response
from prometheus_client import (
    CONTENT_TYPE_LATEST,
    CollectorRegistry,
    Counter,
    Histogram,
    generate_latest,
)
from prometheus_client.values import MutexValue
from starlette.types import ASGIApp, Message, Receive, Scope, Send

from server.core.errors import AppError


class Metrics:
    def __init__(self) -> None:
        self.registry = CollectorRegistry()
        self.requests = Counter(
            "marsyard_http_requests",
            "HTTP requests by method, route and status",
            ["method", "route", "status"],
            registry=self.registry,
        )
        self.latency = Histogram(
            "marsyard_http_request_duration_seconds",
            "HTTP request latency by route",
            ["method", "route"],
            buckets=(0.001, 0.0025, 0.005, 0.01, 0.025, 0.05, 0.1, 0.25, 0.5, 1, 2.5, 5),
            registry=self.registry,
        )
        self.logins = Counter(
            "marsyard_logins",
            "Login attempts by kind (session, token) and result",
            ["kind", "result"],
            registry=self.registry,
        )
        self.failures = Counter(
            "marsyard_http_failures",
            "Responses with status 5xx by route",
            ["route"],
            registry=self.registry,
        )

    @contextmanager
    def count_login(self, kind: str) -> Iterator[None]:
        try:
            yield
        except AppError as exc:
            result = "throttled" if exc.status_code == 429 else "failed"
            self.logins.labels(kind, result).inc()
            raise
        self.logins.labels(kind, "ok").inc()

    def render(self) -> Response:
        return Response(generate_latest(self.registry), media_type=CONTENT_TYPE_LATEST)


class Tally:
    """One sample's value, as prometheus_client's `MutexValue` keeps it, without the lock:
    for the values only the event loop's thread changes (the middleware's)."""

    __slots__ = ("exemplar", "value")

    def __init__(self, value: float = 0.0) -> None:
        self.value = value
        self.exemplar: Any = None

    def inc(self, amount: float) -> None:
        self.value += amount

    def set(self, value: float, timestamp: float | None = None) -> None:
        self.value = value
        self.exemplar = None

    def set_exemplar(self, exemplar: Any) -> None:
        self.exemplar = exemplar

    def get(self) -> float:
        return self.value

    def get_exemplar(self) -> Any:
        return self.exemplar


def _unlocked(child: Any, *names: str) -> bool:
    """Give `child` (a labelled counter or histogram) a `Tally` for each value it keeps in
    the attributes `names` (a value or a list of them), each holding what it held; False,
    leaving `child` as it is, when one is not a `MutexValue` (or already a `Tally`)."""
    held = [getattr(child, name, None) for name in names]
    values = [v for value in held for v in (value if isinstance(value, list) else [value])]
    if not all(type(value) in (MutexValue, Tally) for value in values):
        return False
    for name, value in zip(names, held, strict=True):
        if isinstance(value, list):
            setattr(child, name, [_tally_of(v) for v in value])
        else:
            setattr(child, name, _tally_of(value))
    return True


def _tally_of(value: Any) -> Tally:
    if isinstance(value, Tally):
        return value
    tally = Tally(value.get())
    tally.exemplar = value.get_exemplar()
    return tally


class _Counts:
    """Where one (method, route, status)'s requests are counted: the children of `Metrics`'
    counters, through their `Tally`s where they could be given one (see the module)."""

    __slots__ = ("children", "tallies")

    def __init__(self, requests: Any, latency: Any, failures: Any) -> None:
        self.children = (requests, latency, failures)
        self.tallies: tuple[Tally, Tally, list[Tally], list[float], Tally | None] | None = None
        if (
            _unlocked(requests, "_value")
            and _unlocked(latency, "_sum", "_buckets")
            and isinstance(getattr(latency, "_upper_bounds", None), list)
            and (failures is None or _unlocked(failures, "_value"))
        ):
            self.tallies = (
                requests._value,
                latency._sum,
                latency._buckets,
                latency._upper_bounds,
                None if failures is None else failures._value,
            )

    def count(self, seconds: float) -> None:
        """What `inc` of the requests' and failures' children and `observe` of the latency's
        do, without their locks where they have tallies."""
        if self.tallies is None:
            requests, latency, failures = self.children
            requests.inc()
            latency.observe(seconds)
            if failures is not None:
                failures.inc()
            return
        requests, latency_sum, buckets, bounds, failures = self.tallies
        requests.value += 1
        latency_sum.value += seconds
        # (as `Histogram.observe`: the first bucket whose bound is at least `seconds`)
        buckets[bisect_left(bounds, seconds)].value += 1
        if failures is not None:
            failures.value += 1


class MetricsMiddleware:
    """Pure ASGI middleware (no per-request task, unlike BaseHTTPMiddleware)."""

    def __init__(
        self, app: ASGIApp, metrics: Metrics, clock: Callable[[], float] = time.perf_counter
    ) -> None:
        self.app = app
        self.metrics = metrics
        self.clock = clock  # (seconds)
        # each (method, route, status)'s children of the counters, as `labels` returns them:
        # the same objects, without its lock and label checks on every request
        self._counts: dict[tuple[str, str, int], _Counts] = {}

    def _counts_of(self, method: str, route: str, status: int) -> _Counts:
        key = (method, route, status)
        counts = self._counts.get(key)
        if counts is None:
            metrics = self.metrics
            counts = self._counts[key] = _Counts(
                metrics.requests.labels(method, route, str(status)),
                metrics.latency.labels(method, route),
                metrics.failures.labels(route) if status >= 500 else None,
            )
        return counts

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        clock = self.clock
        start = clock()
        status_code = 500

        async def send_wrapper(message: Message) -> None:
            nonlocal status_code
            if message["type"] == "http.response.start":
                status_code = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            # (no route: none matched, or the answer came before routing, as a body limit's)
            route = getattr(scope.get("route"), "path", None) or "unmatched"
            counts = self._counts_of(scope["method"], route, status_code)
            counts.count(clock() - start)
