"""The safety headers every answer gets (`server.core.guards.SecurityHeadersMiddleware`): added
once, never twice, whatever case an answer names its own in, and the answer's own headers left
as they were (a `Response` sent twice sends what it sent the first time)."""

from __future__ import annotations

from collections.abc import Iterable
from typing import Any

import pytest
from starlette.responses import Response
from starlette.types import Receive, Scope, Send

from server.core.guards import SecurityHeadersMiddleware

NOSNIFF = (b"x-content-type-options", b"nosniff")
NO_STORE = (b"cache-control", b"no-store")


async def _sent_headers(path: str, headers: Iterable[tuple[bytes, bytes]]) -> list[Any]:
    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        await send({"type": "http.response.start", "status": 200, "headers": headers})
        await send({"type": "http.response.body", "body": b""})

    sent: list[Any] = []

    async def send(message: Any) -> None:
        sent.append(message)

    async def receive() -> Any:
        return {"type": "http.request", "body": b""}

    scope = {"type": "http", "method": "GET", "path": path}
    await SecurityHeadersMiddleware(app)(scope, receive, send)
    assert [message["type"] for message in sent] == ["http.response.start", "http.response.body"]
    return list(sent[0]["headers"])


@pytest.mark.parametrize(
    ("path", "headers", "expected"),
    [
        ("/api/me", [], [NOSNIFF, NO_STORE]),
        ("/index.html", [], [NOSNIFF]),
        ("/api/me", [(b"Cache-Control", b"max=1")], [(b"Cache-Control", b"max=1"), NOSNIFF]),
        ("/", [(b"X-Content-Type-Options", b"nosniff")], [(b"X-Content-Type-Options", b"nosniff")]),
        ("/api/x", [NO_STORE, NOSNIFF], [NO_STORE, NOSNIFF]),
        ("/api/x", ((b"a", b"1"),), [(b"a", b"1"), NOSNIFF, NO_STORE]),  # (a tuple)
        ("/api/x", (pair for pair in [(b"a", b"1")]), [(b"a", b"1"), NOSNIFF, NO_STORE]),
    ],
)  # fmt: skip
async def test_each_answer_gets_what_it_lacks(
    path: str, headers: Iterable[tuple[bytes, bytes]], expected: list[Any]
) -> None:
    assert await _sent_headers(path, headers) == expected


async def test_an_answers_own_headers_are_left_as_they_were() -> None:
    response = Response(b"{}", media_type="application/json")
    own = list(response.raw_headers)
    sent: list[Any] = []

    async def app(scope: Scope, receive: Receive, send: Send) -> None:
        await response(scope, receive, send)

    async def send(message: Any) -> None:
        sent.append(message)

    async def receive() -> Any:
        return {"type": "http.request", "body": b""}

    middleware = SecurityHeadersMiddleware(app)
    for path in ("/api/me", "/index.html"):
        await middleware({"type": "http", "method": "GET", "path": path}, receive, send)
    assert response.raw_headers == own
    assert sent[0]["headers"] == [*own, NOSNIFF, NO_STORE]
    assert sent[2]["headers"] == [*own, NOSNIFF]  # (no no-store left over from the first)
