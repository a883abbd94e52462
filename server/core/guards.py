"""What every HTTP answer gets whatever the route: a body limit, and the safety headers.

`BodyLimitMiddleware` refuses a request body past its limit with 413 before reading it (from
`Content-Length`), or the moment a chunked body passes it; the limit is `max_body_bytes`
unless `larger` names a bigger one for a path; it sits inside the metrics (`server.app`), which
count its 413 as they count any answer. `SecurityHeadersMiddleware` marks every answer
`X-Content-Type-Options: nosniff`, and every API answer `Cache-Control: no-store` unless its
route said otherwise (login and token answers hold credentials; no API answer is worth a
shared cache's copy).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import orjson
from starlette.types import ASGIApp, Message, Receive, Scope, Send

BODY_METHODS = frozenset({"POST", "PUT", "PATCH", "DELETE"})


def _too_large(limit: int) -> tuple[Message, Message]:
    body = orjson.dumps({"detail": f"the request body is larger than {limit} bytes"})
    start: Message = {
        "type": "http.response.start",
        "status": 413,
        "headers": [
            (b"content-type", b"application/json"),
            (b"content-length", str(len(body)).encode()),
            (b"connection", b"close"),
        ],
    }
    return start, {"type": "http.response.body", "body": body}


class BodyLimitMiddleware:
    def __init__(self, app: ASGIApp, limit: int, larger: Mapping[str, int] | None = None) -> None:
        self.app = app
        self.limit = limit
        self.larger = dict(larger or {})

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http" or scope["method"] not in BODY_METHODS:
            await self.app(scope, receive, send)
            return
        limit = self.larger.get(scope["path"], self.limit)
        for name, value in scope["headers"]:
            if name == b"content-length":
                try:
                    declared = int(value)
                except ValueError:
                    declared = limit + 1
                if declared > limit:
                    for message in _too_large(limit):
                        await send(message)
                    return
        received = 0
        refused = False

        async def limited_receive() -> Message:
            nonlocal received, refused
            if refused:
                return {"type": "http.disconnect"}
            message = await receive()
            if message["type"] == "http.request":
                received += len(message.get("body", b""))
                if received > limit:
                    refused = True
                    for answer in _too_large(limit):
                        await send(answer)
                    return {"type": "http.disconnect"}
            return message

        async def guarded_send(message: Message) -> None:
            if not refused:  # the 413 is the answer; what the route makes of it is dropped
                await send(message)

        await self.app(scope, limited_receive, guarded_send)


NOSNIFF = (b"x-content-type-options", b"nosniff")
NO_STORE = (b"cache-control", b"no-store")


def _safety_headers(headers: Sequence[tuple[bytes, bytes]], api: bool) -> list[Any] | None:
    """An answer's `headers` and what they lack of `NOSNIFF` and, for an API answer (`api`),
    `NO_STORE`; None when they lack neither."""
    nosniff = no_store = False
    for name, _ in headers:
        name = name.lower()
        if name == b"x-content-type-options":
            nosniff = True
        elif name == b"cache-control":
            no_store = True
    if nosniff and (no_store or not api):
        return None
    added = [*headers]  # (a new list: the answer's own may be kept by its `Response`)
    if not nosniff:
        added.append(NOSNIFF)
    if api and not no_store:
        added.append(NO_STORE)
    return added


class SecurityHeadersMiddleware:
    def __init__(self, app: ASGIApp) -> None:
        self.app = app

    async def __call__(self, scope: Scope, receive: Receive, send: Send) -> None:
        if scope["type"] != "http":
            await self.app(scope, receive, send)
            return
        api = scope["path"].startswith("/api/")

        async def send_with_headers(message: Message) -> None:
            if message["type"] == "http.response.start":
                # the message itself changed, not copied (each is made for one `send`, as
                # Starlette's own middleware takes it)
                headers = message.get("headers", ())
                if not isinstance(headers, list | tuple):  # (any iterable, in ASGI)
                    headers = message["headers"] = list(headers)
                added = _safety_headers(headers, api)
                if added is not None:
                    message["headers"] = added
            await send(message)

        await self.app(scope, receive, send_with_headers)
