"""Prometheus metrics of one app (its own registry, so several apps can live in one process)."""

from __future__ import annotations

import time
from collections.abc import Iterator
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


class MetricsMiddleware:
    """Pure ASGI middleware (no per-request task, unlike BaseHTTPMiddleware)."""

    def __init__(self, app: ASGIApp, metrics: Metrics) -> None:
        self.app = app
        self.metrics = metrics
        # each (method, route, status)'s children of the counters, as `labels` returns them:
        # the same objects, without its lock and label checks on every request
        self._children: dict[tuple[str, str, int], tuple[Any, Any, Any]] = {}

    def _children_of(self, method: str, route: str, status: int) -> tuple[Any, Any, Any]:
        key = (method, route, status)
        children = self._children.get(key)
        if children is None:
            metrics = self.metrics
            children = self._children[key] = (
                metrics.requests.labels(method, route, str(status)),
                metrics.latency.labels(method, route),
                metrics.failures.labels(route) if status >= 500 else None,
            )
        return children

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        start = time.perf_counter()
        status_code = 500

        async def send_wrapper(message: Message) -> None:
            nonlocal status_code
            if message["type"] == "http.response.start":
                status_code = message["status"]
            await send(message)

        try:
            await self.app(scope, receive, send_wrapper)
        finally:
            route = getattr(scope.get("route"), "path", None) or "unmatched"
            requests, latency, failures = self._children_of(scope["method"], route, status_code)
            requests.inc()
            latency.observe(time.perf_counter() - start)
            if failures is not None:
                failures.inc()
