"""The requests' metrics (`server.core.metrics`): counted without prometheus_client's locks,
rendered as its locked counters render the same requests, to the byte."""

from __future__ import annotations

import re
from collections.abc import Iterator
from typing import Any

import pytest
from prometheus_client import generate_latest
from prometheus_client.values import MutexValue
from starlette.responses import PlainTextResponse
from starlette.types import Receive, Scope, Send

import server.core.metrics as metrics_module
from server.core.metrics import Metrics, MetricsMiddleware, Tally

# (method, route, status, seconds): on and around the buckets' bounds, past the last, a 5xx,
# an answer never started (an error: counted as a 500), routes and statuses seen again
REQUESTS = [
    ("GET", "/api/me", 200, 0.0004),
    ("GET", "/api/me", 200, 0.001),
    ("GET", "/api/me", 200, 0.0010001),
    ("GET", "/api/me", 404, 0.0025),
    ("POST", "/api/runs", 201, 0.3),
    ("POST", "/api/runs", 500, 7.0),
    ("GET", "/healthz", 200, 0.0),
    ("GET", "/api/me", 200, 5.0),
    ("GET", "/api/runs/{run_id}", None, 0.05),
    ("GET", "/api/runs/{run_id}", None, 0.051),
    ("POST", "/api/runs", 500, 0.01),
    ("GET", "/api/me", 404, 1.5),
]


class _Route:
    def __init__(self, path: str) -> None:
        self.path = path


class _Clock:
    """A clock that reads what it is told, in turn (a request's start, then its end)."""

    def __init__(self) -> None:
        self.readings: Iterator[float] = iter(())

    def __call__(self) -> float:
        return next(self.readings)


async def _count(metrics: Metrics, requests: list[tuple[str, str, int | None, float]]) -> None:
    clock = _Clock()

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        scope["route"] = _Route(scope["path"])
        status = scope["answer"]
        if status is None:
            raise RuntimeError("no answer")
        await PlainTextResponse("", status_code=status)(scope, receive, send)

    middleware = MetricsMiddleware(app, metrics, clock=clock)

    async def receive() -> Any:
        return {"type": "http.request", "body": b""}

    async def send(message: Any) -> None:
        pass

    for method, path, status, seconds in requests:
        clock.readings = iter((0.0, seconds))
        scope = {"type": "http", "method": method, "path": path, "answer": status}
        try:
            await middleware(scope, receive, send)
        except RuntimeError:
            assert status is None


def _locked(requests: list[tuple[str, str, int | None, float]]) -> Metrics:
    """The same requests counted by prometheus_client's own `inc` and `observe`."""
    metrics = Metrics()
    for method, route, status, seconds in requests:
        code = 500 if status is None else status
        metrics.requests.labels(method, route, str(code)).inc()
        metrics.latency.labels(method, route).observe(seconds)
        if code >= 500:
            metrics.failures.labels(route).inc()
    return metrics


def _rendered(metrics: Metrics) -> str:
    """The metrics' text, each series' creation time left out (each counter has its own)."""
    text = generate_latest(metrics.registry).decode()
    return re.sub(r"(?m)^(\w+_created\{.*\}) \S+$", r"\1 T", text)


async def test_the_counts_render_as_prometheus_clients_locked_counters() -> None:
    ours = Metrics()
    await _count(ours, REQUESTS)
    theirs = _locked(REQUESTS)
    assert _rendered(ours) == _rendered(theirs)
    text = _rendered(ours)
    assert 'marsyard_http_requests_total{method="GET",route="/api/me",status="200"} 4.0' in text
    assert 'marsyard_http_failures_total{route="/api/runs/{run_id}"} 2.0' in text
    assert (
        'marsyard_http_request_duration_seconds_bucket{le="0.001",method="GET",route="/api/me"}'
        " 2.0" in text
    )
    # and the next requests count on from there, as theirs
    await _count(ours, REQUESTS[:3])
    assert _rendered(ours) == _rendered(_locked(REQUESTS + REQUESTS[:3]))


async def test_the_counted_children_have_no_lock() -> None:
    metrics = Metrics()
    await _count(metrics, REQUESTS[:1])
    requests = metrics.requests.labels("GET", "/api/me", "200")
    latency = metrics.latency.labels("GET", "/api/me")
    assert type(requests._value) is Tally and type(latency._sum) is Tally
    assert all(type(bucket) is Tally for bucket in latency._buckets)
    assert type(metrics.logins.labels("token", "ok")._value) is MutexValue  # (not counted here)


async def test_values_of_another_kind_keep_their_locks(monkeypatch: pytest.MonkeyPatch) -> None:
    """Values that are not prometheus_client's `MutexValue` (its multiprocess mode's, or
    another version's) are counted through `inc` and `observe`, as they are."""
    monkeypatch.setattr(metrics_module, "MutexValue", type("Other", (), {}))
    ours = Metrics()
    await _count(ours, REQUESTS)
    assert type(ours.requests.labels("GET", "/api/me", "200")._value) is MutexValue
    assert _rendered(ours) == _rendered(_locked(REQUESTS))
