"""Request dependencies as typed aliases, so a handler's signature shows what it needs.

Authentication: a bearer token (`Authorization: Bearer ...`) for programs, or the session
cookie for browsers; a cookie request that changes state must carry `X-CSRF-Token`.

Every dependency here (and in the routers) is `async def`, even when it awaits nothing:
FastAPI runs a plain `def` dependency in a worker thread, a handoff dearer than the work.
"""

from __future__ import annotations

from collections.abc import Callable, Coroutine
from contextlib import AbstractAsyncContextManager
from dataclasses import dataclass
from typing import Annotated, Any

from fastapi import Depends, Request, Response
from fastapi.routing import APIRoute
from sqlalchemy.ext.asyncio import AsyncSession
from starlette.requests import HTTPConnection

from server.accounts import service as accounts
from server.accounts.models import BrowserSession, Role, User
from server.core.dependency_plan import compile_plan, plan_handler
from server.core.errors import Forbidden, Unauthorized
from server.core.route_handler import Handler, direct_app, direct_handler, with_file_stack
from server.core.security import PasswordHasher
from server.core.settings import Settings
from server.runtime import Runtime, runtime_of

SESSION_COOKIE = "marsyard_session"
CSRF_HEADER = "X-CSRF-Token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_PRINCIPAL_KEY = "marsyard.principal"  # the request's scope: (session, its Principal)
_UNIT_KEY = "marsyard.unit"  # the request's scope: (its unit of work, the session), once open

_Unit = tuple[AbstractAsyncContextManager[AsyncSession], AsyncSession]


class UnitOfWorkRoute(APIRoute):
    """A route whose request's unit of work (`SessionDep`, opened by the first dependency
    that asks for it) ends as the route's handler returns, before the response is sent: a
    2xx means it is stored; any error rolls it back (`Database.transaction`). The route's
    dependencies, validation and handler all run as on any route.

    (What a `yield` dependency of scope "function" does, without FastAPI's wrapping of one:
    two context managers, an exit stack's entry and a cancel scope a request, dearer than
    the unit of work itself on a small read.)

    Its dependencies are solved by a plan compiled once, as the route is built, in the order
    and with the answers of FastAPI's solver, which it calls where the plan cannot do
    (`server.core.dependency_plan`); its request, by one handler where the route allows
    (`server.core.route_handler`), else by FastAPI's."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        # a request of the shape the app's routes have skips FastAPI's per-request wrapping
        # (`server.core.route_handler`); FastAPI's route app, given the file stack its
        # handler needs (the app leaves FastAPI's middleware for it out), answers the rest
        fastapi_app = with_file_stack(self.app)
        direct = direct_handler(self)
        if direct is None:
            self.app = fastapi_app
        else:
            self.app = direct_app(self, _ending_unit_of_work(direct), fastapi_app)

    def get_route_handler(self) -> Callable[[Request], Coroutine[Any, Any, Response]]:
        handler = super().get_route_handler()
        plan = compile_plan(self.dependant)
        if plan is not None:
            handler = plan_handler(handler, plan)
        return _ending_unit_of_work(handler)


def _ending_unit_of_work(handler: Handler) -> Handler:
    """`handler`, then the end of its request's unit of work (see `UnitOfWorkRoute`)."""

    async def handle(request: Request) -> Response:
        scope = request.scope
        scope[_UNIT_KEY] = None
        try:
            response = await handler(request)
        except BaseException as exc:
            unit: _Unit | None = scope.pop(_UNIT_KEY, None)
            if unit is not None:  # rolls back (or commits, `keeps_changes`), re-raises
                await unit[0].__aexit__(type(exc), exc, exc.__traceback__)
            raise
        unit = scope.pop(_UNIT_KEY, None)
        if unit is not None:
            await unit[0].__aexit__(None, None, None)
        return response

    return handle


async def get_db_session(request: Request) -> AsyncSession:
    """The request's unit of work, opened here; its route (`UnitOfWorkRoute`) ends it."""
    scope = request.scope
    if _UNIT_KEY not in scope:  # (a route of another class would never end it)
        raise RuntimeError(f"{scope.get('path')}: SessionDep needs a UnitOfWorkRoute")
    unit: _Unit | None = scope[_UNIT_KEY]
    if unit is None:
        transaction = runtime_of(request).db.transaction()
        unit = scope[_UNIT_KEY] = (transaction, await transaction.__aenter__())
    return unit[1]


async def get_settings(request: Request) -> Settings:
    return runtime_of(request).settings


async def get_hasher(request: Request) -> PasswordHasher:
    return runtime_of(request).hasher


async def get_runtime(request: Request) -> Runtime:
    return runtime_of(request)


# committed before the response is sent, so a 2xx means it is stored (`UnitOfWorkRoute`)
SessionDep = Annotated[AsyncSession, Depends(get_db_session)]
SettingsDep = Annotated[Settings, Depends(get_settings)]
HasherDep = Annotated[PasswordHasher, Depends(get_hasher)]
RuntimeDep = Annotated[Runtime, Depends(get_runtime)]


@dataclass
class Principal:
    """Who is calling, and by which credential: both read in the request's own session (the
    user as a detached `User`: `session.get` reads it afresh)."""

    user: User
    credential: accounts.Credential

    @property
    def via_cookie(self) -> bool:
        return self.credential.kind is BrowserSession


def bearer_token(connection: HTTPConnection) -> str | None:
    """The token of an `Authorization: Bearer ...` header (requests and websockets)."""
    # the first such header, as `connection.headers.get` finds it, from the scope's own list
    # (its names lowercase, as ASGI has them): without the `Headers` made for it, a request
    for name, raw in connection.scope["headers"]:
        if name == b"authorization":
            scheme, _, value = raw.decode("latin-1").partition(" ")
            if scheme.lower() == "bearer" and value.strip():
                return value.strip()
            return None
    return None


async def resolve_principal(request: Request, session: AsyncSession) -> Principal:
    """Who is calling, read in the request's session (the one its handler uses: one unit of
    work a request), once however many dependencies ask. A bearer token wins; then the
    cookie is not looked at."""
    known = request.scope.get(_PRINCIPAL_KEY)
    if known is not None and known[0] is session:
        return known[1]
    principal = await _read_principal(request, session)
    request.scope[_PRINCIPAL_KEY] = (session, principal)
    return principal


async def _read_principal(request: Request, session: AsyncSession) -> Principal:
    token = bearer_token(request)
    if token is not None:
        return Principal(*await accounts.resolve_api_token(session, token))
    cookie = request.cookies.get(SESSION_COOKIE)
    if not cookie:
        raise Unauthorized()
    settings = runtime_of(request).settings
    user, browser_session = await accounts.resolve_browser_session(session, settings, cookie)
    if request.method not in SAFE_METHODS:
        accounts.check_csrf(browser_session, request.headers.get(CSRF_HEADER))
    return Principal(user, browser_session)


# each of these takes the request's session from the request itself (`get_db_session`: the
# one unit of work), not as a dependency of its own: a node less for FastAPI to solve on
# every request
async def get_principal(request: Request) -> Principal:
    return await resolve_principal(request, await get_db_session(request))


CurrentPrincipal = Annotated[Principal, Depends(get_principal)]


async def get_current_user(request: Request) -> User:
    return (await resolve_principal(request, await get_db_session(request))).user


CurrentUser = Annotated[User, Depends(get_current_user)]


async def get_current_teacher(request: Request) -> User:
    user = (await resolve_principal(request, await get_db_session(request))).user
    if user.role not in (Role.teacher, Role.admin):
        raise Forbidden("Teachers and admins only")
    return user


async def get_current_admin(request: Request) -> User:
    user = (await resolve_principal(request, await get_db_session(request))).user
    if user.role is not Role.admin:
        raise Forbidden("Admins only")
    return user


CurrentTeacher = Annotated[User, Depends(get_current_teacher)]
CurrentAdmin = Annotated[User, Depends(get_current_admin)]
