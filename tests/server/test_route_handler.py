"""Routes' requests handled by one function (`server.core.route_handler`): on every route of
the app, and on routes of each shape it handles, the answer (status, headers, body) is the one
FastAPI's own route app gives; a request FastAPI must see still reaches it."""

from __future__ import annotations

import re
from collections.abc import AsyncIterator
from typing import Annotated, Any

import httpx
import pytest
from fastapi import (
    APIRouter,
    BackgroundTasks,
    Depends,
    FastAPI,
    HTTPException,
    Response,
    UploadFile,
)
from fastapi.exceptions import ResponseValidationError
from fastapi.params import Form
from fastapi.responses import PlainTextResponse
from fastapi.routing import APIRoute
from pydantic import BaseModel

import server.core.route_handler as route_handler
from server.app import MarsYardApp, create_app
from server.core.route_handler import direct_handler
from server.core.settings import Settings
from server.deps import UnitOfWorkRoute
from tests.server.conftest import MakeActor, client_for

QUERIES = ("?offset=3&limit=7&q=ro&id=1&id=2", "?offset=-1&limit=abc&format=nope")
# bodies no route accepts (a 422 before its handler runs: nothing changes)
BAD_BODIES = (
    (b"[1]", "application/json"),
    (b"not json", "application/json"),
    (b'{"name": 5}', "text/plain"),
    (b'{"name": 5', "application/vnd.marsyard+json"),
)


def _routes(app: FastAPI) -> list[APIRoute]:
    return [route for route in app.router.routes if isinstance(route, APIRoute)]


def _handled_directly(route: APIRoute) -> bool:
    return route.app.__qualname__.startswith(route_handler.direct_app.__name__ + ".")


def _answer(response: httpx.Response) -> tuple[int, list[tuple[str, str]], bytes]:
    return response.status_code, response.headers.multi_items(), response.content


def test_every_route_of_the_app_but_a_form_is_handled_directly(settings: Settings) -> None:
    routes = _routes(create_app(settings))
    assert len(routes) > 40
    left = [route for route in routes if direct_handler(route) is None]
    assert [route.path for route in left] == ["/api/auth/token"]  # (OAuth2's form)
    assert all(isinstance(route.body_field.field_info, Form) for route in left)  # type: ignore[union-attr]


async def test_every_route_answers_as_fastapis_route_app_does(
    settings: Settings, app: FastAPI, make_actor: MakeActor, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Reads with good and bad parameters and credentials, and writes with bodies no route
    takes, answered by the app and by one built without direct handlers, on one database."""
    admin = await make_actor("admin")
    monkeypatch.setattr(route_handler, "DIRECT", False)
    fastapis = create_app(settings)
    monkeypatch.undo()
    assert not any(_handled_directly(route) for route in _routes(fastapis))
    assert sum(_handled_directly(route) for route in _routes(app)) > 40
    strangers: tuple[dict[str, str], ...] = ({}, {"Authorization": "Bearer not-a-token"})
    async with (
        fastapis.router.lifespan_context(fastapis),
        client_for(app) as ours,
        client_for(fastapis) as theirs,
    ):
        compared = 0
        for route in _routes(app):
            if route.path == "/metrics":  # (compared below: its latencies differ)
                continue
            method = sorted(route.methods)[0]
            path = re.sub(r"\{[^}]+\}", "1", route.path)
            if method == "GET":
                requests = [
                    *((path + query, admin.headers, None, None) for query in QUERIES),
                    *((path, headers, None, None) for headers in strangers),
                ]
                if route.param_convertors:  # (a path parameter of the wrong type)
                    requests.append(
                        (re.sub(r"\{[^}]+\}", "abc", route.path), admin.headers, None, None)
                    )
            elif route.body_field is not None:
                requests = [(path, admin.headers, *bad) for bad in BAD_BODIES]
            else:
                continue  # (it would run, and change something)
            for url, headers, body, content_type in requests:
                if content_type is not None:
                    headers = headers | {"content-type": content_type}
                answers = [
                    _answer(await http.request(method, url, headers=headers, content=body))
                    for http in (ours, theirs)
                ]
                assert answers[0] == answers[1], (method, url, headers, body)
                assert method == "GET" or answers[0][0] >= 400
                compared += 1
        assert compared > 150
        # each app counted the same requests, by route and status
        counted = [
            sorted(
                line
                for line in (await http.get("/metrics", headers=admin.headers)).text.splitlines()
                if line.startswith("marsyard_http_requests_total")
            )
            for http in (ours, theirs)
        ]
        assert len(counted[0]) > 40
        assert counted[0] == counted[1]


class Item(BaseModel):
    name: str
    size: int = 0


async def _sets_status_and_header(response: Response) -> str:
    response.status_code = 202
    response.headers["x-set-by"] = "dependency"
    return "set"


async def _yields_a_value() -> AsyncIterator[str]:
    yield "yielded"


async def _value() -> str:
    return "plain"


def _shapes_app() -> FastAPI:
    """An app with a route of each shape the direct handler takes on."""
    app = FastAPI()
    app.router.route_class = UnitOfWorkRoute

    @app.get("/model", response_model=Item)
    async def model(size: int = 1) -> Any:
        return {"name": "rover", "size": size, "extra": "dropped"}

    @app.get("/no-model")
    async def no_model() -> Any:
        return {"when": [1, 2.5, None]}

    @app.get("/by-dependency")
    async def by_dependency(set_by: Annotated[str, Depends(_sets_status_and_header)]) -> dict:
        return {"set": set_by}

    @app.get("/own-response")
    async def own_response() -> Response:
        return PlainTextResponse("mine", status_code=203, headers={"x-own": "1"})

    @app.delete("/gone", status_code=204)
    async def gone() -> None:
        return None

    @app.get("/text", response_class=PlainTextResponse, response_model=str)
    async def text() -> Any:
        return "plain text"

    @app.post("/items", response_model=Item, status_code=201)
    async def create(item: Item) -> Item:
        return item

    @app.get("/refused")
    async def refused() -> None:
        raise HTTPException(status_code=418, detail="no", headers={"x-why": "teapot"})

    @app.get("/wrong-answer", response_model=Item)
    async def wrong_answer() -> Any:
        return {"size": "big"}

    @app.get("/value")
    async def value(got: Annotated[str, Depends(_value)]) -> dict:
        return {"got": got}

    return app


SHAPE_REQUESTS: tuple[tuple[str, str, bytes | None, dict[str, str]], ...] = (
    ("GET", "/model?size=3", None, {}),
    ("GET", "/model?size=x", None, {}),
    ("GET", "/no-model", None, {}),
    ("GET", "/by-dependency", None, {}),
    ("GET", "/own-response", None, {}),
    ("DELETE", "/gone", None, {}),
    ("GET", "/text", None, {}),
    ("POST", "/items", b'{"name": "r", "size": 2}', {"content-type": "application/json"}),
    ("POST", "/items", b'{"name": "r"', {"content-type": "application/json"}),
    ("POST", "/items", b'{"name": "r"}', {"content-type": "text/plain"}),
    ("POST", "/items", b'{"name": "r"}', {}),
    ("POST", "/items", b"", {"content-type": "application/json"}),
    ("GET", "/refused", None, {}),
    ("GET", "/value", None, {}),
)


async def test_each_shape_answers_as_fastapis_route_app_does(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    ours = _shapes_app()
    assert all(_handled_directly(route) for route in _routes(ours))
    monkeypatch.setattr(route_handler, "DIRECT", False)
    theirs = _shapes_app()
    monkeypatch.undo()
    assert not any(_handled_directly(route) for route in _routes(theirs))
    async with client_for(ours) as ours_http, client_for(theirs) as theirs_http:
        for method, path, body, headers in SHAPE_REQUESTS:
            answers = [
                _answer(await http.request(method, path, content=body, headers=headers))
                for http in (ours_http, theirs_http)
            ]
            assert answers[0] == answers[1], (method, path, body, headers)
        answer = await ours_http.get("/by-dependency")
        assert (answer.status_code, answer.headers["x-set-by"]) == (202, "dependency")
        for http in (ours_http, theirs_http):
            with pytest.raises(ResponseValidationError):
                await http.get("/wrong-answer")


async def test_a_request_while_overridden_goes_fastapis_way() -> None:
    """An override may be a `yield` dependency, which only FastAPI's route app runs."""
    app = _shapes_app()
    app.dependency_overrides[_value] = _yields_a_value
    async with client_for(app) as http:
        assert (await http.get("/value")).json() == {"got": "yielded"}
        app.dependency_overrides.clear()
        assert (await http.get("/value")).json() == {"got": "plain"}


def _layers(app: FastAPI) -> list[str]:
    layer: Any = app.build_middleware_stack()
    names = []
    while layer is not app.router:
        names.append(type(layer).__name__)
        layer = layer.app
    return names


def test_the_apps_middleware_leaves_out_the_layers_it_does_not_use(settings: Settings) -> None:
    assert _layers(create_app(settings)) == [
        "ServerErrorMiddleware",
        "SecurityHeadersMiddleware",
        "MetricsMiddleware",  # (outside the body limit: its 413s are counted)
        "BodyLimitMiddleware",
        "ExceptionMiddleware",
    ]


async def test_fastapis_handler_still_has_its_exit_stacks() -> None:
    """Where FastAPI's handler answers (a `yield` dependency, `BackgroundTasks`, a form's
    file, a route of another class), with the app's middleware or without it."""
    app = MarsYardApp()
    app.router.route_class = UnitOfWorkRoute
    ran: list[str] = []
    uploads: list[UploadFile] = []

    @app.get("/yields")
    async def yields(value: Annotated[str, Depends(_yields_a_value)]) -> dict:
        return {"value": value}

    @app.get("/later")
    async def later(tasks: BackgroundTasks) -> dict:
        tasks.add_task(ran.append, "later")
        return {}

    @app.post("/upload")
    async def upload(file: UploadFile) -> dict:
        uploads.append(file)
        return {"size": len(await file.read())}

    assert "AsyncExitStackMiddleware" not in _layers(app)
    async with client_for(app) as http:
        assert (await http.get("/yields")).json() == {"value": "yielded"}
        assert (await http.get("/later")).status_code == 200
        answer = await http.post("/upload", files={"file": ("a.txt", b"abc")})
        assert answer.json() == {"size": 3}
    assert ran == ["later"]
    assert uploads[0].file.closed  # (closed on the route's stack, after the answer)

    async def plain() -> dict:
        return {"plain": True}

    app.router.routes.append(APIRoute("/plain", plain))  # (FastAPI's own route class)
    assert "AsyncExitStackMiddleware" in _layers(app)
    del app.router.routes[-1]
    included = APIRouter(route_class=UnitOfWorkRoute)
    included.get("/included")(later)  # (an included router's routes: FastAPI's handler)
    app.include_router(included)
    assert "AsyncExitStackMiddleware" in _layers(app)
    app.router.routes.append(APIRoute("/plain", plain))
    app.middleware_stack = None
    async with client_for(app) as http:
        assert (await http.get("/plain")).json() == {"plain": True}
        assert (await http.get("/included")).json() == {}
        assert (await http.get("/yields")).json() == {"value": "yielded"}
    assert ran == ["later", "later"]
