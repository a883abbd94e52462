"""The request edges of `server.deps` and `server.runtime`: the bearer token, read from the
scope's own headers, and the app's runtime, read from its state."""

from __future__ import annotations

from pathlib import Path

import pytest
from starlette.applications import Starlette
from starlette.requests import HTTPConnection, Request
from starlette.websockets import WebSocket

from server.app import create_app
from server.deps import bearer_token
from server.runtime import Runtime, runtime_of
from tests.server.conftest import make_settings


def _scope(kind: str, *headers: tuple[bytes, bytes]) -> dict[str, object]:
    return {"type": kind, "path": "/api/me", "headers": [(b"host", b"yard"), *headers]}


@pytest.mark.parametrize(
    ("headers", "token"),
    [
        ([(b"authorization", b"Bearer abc")], "abc"),
        ([(b"authorization", b"bearer  abc ")], "abc"),
        ([(b"authorization", b"BEARER abc")], "abc"),
        ([(b"authorization", b"Basic abc")], None),
        ([(b"authorization", b"Bearer ")], None),
        ([(b"authorization", b"Bearer")], None),
        ([(b"authorization", b"")], None),
        ([], None),
        # the first header counts, as `headers.get` reads it
        ([(b"authorization", b"Basic abc"), (b"authorization", b"Bearer def")], None),
        ([(b"authorization", b"Bearer abc"), (b"authorization", b"Bearer def")], "abc"),
        ([(b"x-authorization", b"Bearer abc")], None),
        ([(b"authorization", "Bearer caf\xe9".encode("latin-1"))], "caf\xe9"),
    ],
)
def test_the_bearer_token_is_what_the_headers_say(
    headers: list[tuple[bytes, bytes]], token: str | None
) -> None:
    request = Request(_scope("http", *headers))
    assert bearer_token(request) == token
    assert bearer_token(request) == _as_headers_read_it(request)
    assert bearer_token(WebSocket(_scope("websocket", *headers), _receive, _send)) == token


def _as_headers_read_it(connection: HTTPConnection) -> str | None:
    scheme, _, value = connection.headers.get("authorization", "").partition(" ")
    return value.strip() if scheme.lower() == "bearer" and value.strip() else None


async def _receive() -> dict[str, object]:
    raise AssertionError("not read")


async def _send(_message: object) -> None:
    raise AssertionError("not sent")


def test_the_runtime_is_the_apps_of_a_request_or_a_websocket(tmp_path: Path) -> None:
    app = create_app(make_settings(tmp_path))
    runtime = runtime_of(app)
    assert isinstance(runtime, Runtime)
    assert runtime_of(Request({**_scope("http"), "app": app})) is runtime
    assert runtime_of(WebSocket({**_scope("websocket"), "app": app}, _receive, _send)) is runtime
    replaced = Runtime(settings=runtime.settings, metrics=runtime.metrics, hasher=runtime.hasher)
    app.state.runtime = replaced  # (as a test may: read afresh each time)
    assert runtime_of(Request({**_scope("http"), "app": app})) is replaced


@pytest.mark.parametrize("runtime", [None, "not a runtime"])
def test_an_app_create_app_did_not_build_has_no_runtime(runtime: object) -> None:
    app = Starlette()
    if runtime is not None:
        app.state.runtime = runtime
    with pytest.raises(TypeError, match="was not built by"):
        runtime_of(app)
    with pytest.raises(TypeError, match="was not built by"):
        runtime_of(Request({**_scope("http"), "app": app}))
