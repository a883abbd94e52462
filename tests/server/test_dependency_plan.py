"""Routes' dependencies solved by compiled plans (`server.core.dependency_plan`): on every
route of the app, the plan answers each request as FastAPI's own solver does (values, errors,
what it raises), and the app's handlers use it; a graph it does not do falls back."""

from __future__ import annotations

import json
import re
from contextlib import AsyncExitStack
from typing import Annotated, Any

import fastapi.routing
import pytest
from fastapi import BackgroundTasks, Depends, FastAPI
from fastapi.dependencies.utils import solve_dependencies
from fastapi.routing import APIRoute
from sqlalchemy.ext.asyncio import AsyncSession
from starlette.requests import Request
from starlette.responses import Response

import server.core.dependency_plan as dependency_plan
from server.accounts.models import User
from server.app import create_app
from server.core.dependency_plan import Plan, compile_plan, plan_handler
from server.core.settings import Settings
from server.deps import _UNIT_KEY, Principal, UnitOfWorkRoute, get_settings
from tests.server.conftest import MakeActor, client_for

QUERIES = (
    b"",
    b"offset=3&limit=7&q=ro&id=1&id=2&school_id=1&mission_id=1&format=csv&direction=up",
    b"offset=-1&limit=abc&school_id=0&mission_id=x&format=nope&q=" + b"x" * 120,
    b"limit=9999&limit=2&offset=&id=",
)
PATH_VALUES = ("1", "abc", "0123456789abcdef")
BODIES: tuple[Any, ...] = (
    fastapi.routing.Undefined,
    {},
    {"name": 5, "username": "x", "password": "pw", "title": None},
    b"not json",
    [1, 2],
)


def _routes(app: FastAPI) -> list[APIRoute]:
    return [route for route in app.router.routes if isinstance(route, APIRoute)]


def _scope(app: FastAPI, route: APIRoute, path_value: str, query: bytes, token: str | None) -> dict:
    path = re.sub(r"\{[^}]+\}", path_value, route.path)
    headers = [(b"host", b"testserver")]
    if token is not None:
        headers.append((b"authorization", f"Bearer {token}".encode()))
    return {
        "type": "http",
        "method": sorted(route.methods)[0],
        "path": path,
        "root_path": "",
        "query_string": query,
        "headers": headers,
        "app": app,
        "path_params": dict.fromkeys(route.param_convertors, path_value),
        _UNIT_KEY: None,
    }


def _same(a: Any, b: Any, a_request: Request, b_request: Request) -> bool:
    """Whether two solved values are the same answer (each run has its own request and
    session, and reads its own copies of the rows)."""
    if a is a_request or b is b_request:
        return a is a_request and b is b_request
    if isinstance(a, dict) and isinstance(b, dict):
        return a.keys() == b.keys() and all(_same(a[k], b[k], a_request, b_request) for k in a)
    if isinstance(a, tuple | list) and type(a) is type(b):
        return len(a) == len(b) and all(
            _same(x, y, a_request, b_request) for x, y in zip(a, b, strict=True)
        )
    if isinstance(a, AsyncSession | Response):
        return type(a) is type(b)
    if isinstance(a, User):
        return isinstance(b, User) and a.id == b.id
    if isinstance(a, Principal):
        return isinstance(b, Principal) and a.user.id == b.user.id and a.via_cookie == b.via_cookie
    if a is b or a == b:
        return True
    if type(a) is type(b) and type(a).__eq__ is object.__eq__:  # (a form, say)
        return vars(a) == vars(b)
    return False


async def _solve(solver: Any, app: FastAPI, route: APIRoute, scope: dict, body: Any) -> Any:
    """What `solver` answers: its values, errors and sub-response, or what it raised."""
    request = Request(scope)
    async with AsyncExitStack() as stack:
        scope["fastapi_inner_astack"] = scope["fastapi_function_astack"] = stack
        try:
            solved = await solver(
                request=request,
                dependant=route.dependant,
                body=body,
                dependency_overrides_provider=route.dependency_overrides_provider,
                async_exit_stack=stack,
                embed_body_fields=route._embed_body_fields,
            )
            answer: Any = (solved.values, solved.errors, solved.response.status_code)
            assert solved.background_tasks is None
            assert not solved.response.headers.raw
        except Exception as exc:
            answer = (type(exc), str(exc), getattr(exc, "detail", None))
        finally:
            unit = scope.pop(_UNIT_KEY, None)
            if unit is not None:  # (a read: rolled back)
                await unit[0].__aexit__(RuntimeError, RuntimeError(), None)
    return answer, request


def _cases(route: APIRoute, token: str) -> list[tuple[str, bytes, str | None, Any]]:
    """(path parameter, query, token, body): each path value with each query, each body, and
    no or a bad token."""
    path_values = PATH_VALUES if route.param_convertors else ("",)
    bodies = BODIES if route.body_field is not None else BODIES[:1]
    return [
        *((value, query, token, bodies[0]) for value in path_values for query in QUERIES),
        *((path_values[0], QUERIES[1], token, body) for body in bodies[1:]),
        *((path_values[0], QUERIES[2], other, bodies[-1]) for other in (None, "not-a-token")),
    ]


async def test_every_route_solves_as_fastapi_does(app: FastAPI, make_actor: MakeActor) -> None:
    admin = await make_actor("admin")
    routes = _routes(app)
    assert len(routes) > 40
    compared = 0
    for route in routes:
        plan = compile_plan(route.dependant)
        assert plan is not None, route.path  # (every route of the app has a plan)
        for path_value, query, token, body in _cases(route, admin.token):
            ours, our_request = await _solve(
                plan.solve, app, route, _scope(app, route, path_value, query, token), body
            )
            theirs, their_request = await _solve(
                solve_dependencies, app, route, _scope(app, route, path_value, query, token), body
            )
            where = (route.path, path_value, query, token == admin.token, body)
            assert _same(ours, theirs, our_request, their_request), where
            compared += 1
    assert compared > 500


async def test_the_apps_handlers_solve_by_their_plans(
    app: FastAPI, make_actor: MakeActor, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Not FastAPI's solver (its name, patched after the routes were built, is not called),
    except while the app overrides a dependency."""
    admin = await make_actor("admin")
    calls: list[Any] = []

    async def counted(**kwargs: Any) -> Any:
        calls.append(kwargs["dependant"].call)
        return await solve_dependencies(**kwargs)

    monkeypatch.setattr(fastapi.routing, "solve_dependencies", counted)
    monkeypatch.setattr(dependency_plan, "solve_dependencies", counted)
    async with client_for(app) as http:
        for path in ("/healthz", "/api/me", "/api/rovers?limit=2", "/api/runs/abc"):
            assert (await http.get(path, headers=admin.headers)).status_code in (200, 422)
        assert calls == []
        app.dependency_overrides[get_settings] = lambda: "overridden"
        try:
            # (the app's own routes: the API's come from routers, which override nothing)
            assert (await http.get("/healthz")).status_code == 200
        finally:
            app.dependency_overrides.clear()
    assert len(calls) == 1  # (FastAPI's solver, for the one request while overridden)


async def test_422s_and_the_openapi_document_are_the_same_to_the_byte(
    settings: Settings, make_actor: MakeActor, app: FastAPI, monkeypatch: pytest.MonkeyPatch
) -> None:
    """Requests that fail validation, on every route with a path parameter or a body (or a
    read), answered by the app and by one built without plans (FastAPI's solver throughout),
    on the same database; and the two apps' OpenAPI documents."""
    admin = await make_actor("admin")
    monkeypatch.setattr(dependency_plan, "PLANNABLE", False)
    unplanned = create_app(settings)
    monkeypatch.undo()
    assert app.openapi() == unplanned.openapi()
    async with (
        unplanned.router.lifespan_context(unplanned),
        client_for(app) as ours,
        client_for(unplanned) as theirs,
    ):
        checked = 0
        for route in _routes(app):
            method = sorted(route.methods)[0]
            fails = route.param_convertors or route.body_field is not None
            if not fails and method != "GET":  # (it would run, and change something)
                continue
            path = re.sub(r"\{[^}]+\}", "0", route.path) + "?offset=-1&limit=x&format=nope"
            body = json.dumps([1]) if route.body_field is not None else None
            headers = admin.headers | {"content-type": "application/json"}
            answers = [
                await http.request(method, path, headers=headers, content=body)
                for http in (ours, theirs)
            ]
            assert answers[0].status_code == answers[1].status_code, route.path
            if answers[0].status_code >= 400:  # (a read's answer may count the requests)
                assert answers[0].content == answers[1].content, route.path
            checked += answers[0].status_code == 422
    assert checked > 20


async def _yields() -> Any:
    yield "yielded"


async def test_a_graph_the_plan_does_not_do_keeps_fastapis_solver() -> None:
    """A `yield` dependency, `BackgroundTasks`: no plan, and the route answers as usual."""
    app = FastAPI()
    app.router.route_class = UnitOfWorkRoute
    ran: list[str] = []

    @app.get("/yields")
    async def yields(value: Annotated[str, Depends(_yields)], limit: int = 1) -> dict:
        return {"value": value, "limit": limit}

    @app.get("/later")
    async def later(tasks: BackgroundTasks) -> dict:
        tasks.add_task(ran.append, "later")
        return {}

    for path in ("/yields", "/later"):
        route = next(r for r in _routes(app) if r.path == path)
        assert compile_plan(route.dependant) is None
    async with client_for(app) as http:
        assert (await http.get("/yields?limit=3")).json() == {"value": "yielded", "limit": 3}
        assert (await http.get("/yields?limit=x")).status_code == 422
        assert (await http.get("/later")).status_code == 200
    assert ran == ["later"]


def test_plans_need_fastapis_helpers(monkeypatch: pytest.MonkeyPatch) -> None:
    """Without them (another FastAPI), no route has a plan; a handler that does not call
    FastAPI's solver by its name is kept as it is: FastAPI's solver everywhere."""
    app = FastAPI()

    @app.get("/")
    async def root() -> None: ...

    route = _routes(app)[0]
    plan = compile_plan(route.dependant)
    assert isinstance(plan, Plan)
    handler = APIRoute.get_route_handler(route)
    assert plan_handler(handler, plan).__globals__["solve_dependencies"] == plan.solve

    async def another_fastapis_handler(request: Request) -> Response:
        return Response()

    assert plan_handler(another_fastapis_handler, plan) is another_fastapis_handler
    monkeypatch.setattr(dependency_plan, "PLANNABLE", False)
    assert compile_plan(route.dependant) is None


@pytest.mark.parametrize(
    "query",
    [
        *QUERIES,
        b"a=1&a=2&b=&c",
        b"name=J%C3%BCrgen+M&x=%zz&&=v&k=%2B",
        "caf\xe9=\xe9t\xe9".encode("latin-1"),
    ],
)
def test_query_params_are_starlettes_own(query: bytes) -> None:
    """The plan's query parameters are those Starlette makes (pairs, names' last values,
    what `getlist` and `get` answer), and the request's own from then on."""
    request = Request({"type": "http", "query_string": query, "headers": []})
    ours = dependency_plan._query_params(request)
    theirs = Request({"type": "http", "query_string": query, "headers": []}).query_params
    assert ours.multi_items() == theirs.multi_items()
    assert dict(ours) == dict(theirs)
    assert all(ours.getlist(key) == theirs.getlist(key) for key in theirs)
    assert str(ours) == str(theirs)
    assert request.query_params is ours
