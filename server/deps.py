"""Request dependencies as typed aliases, so a handler's signature shows what it needs.

Authentication: a bearer token (`Authorization: Bearer ...`) for programs, or the session
cookie for browsers; a cookie request that changes state must carry `X-CSRF-Token`.

Every dependency here (and in the routers) is `async def`, even when it awaits nothing:
FastAPI runs a plain `def` dependency in a worker thread, a handoff dearer than the work.
"""

from __future__ import annotations

from collections.abc import AsyncIterator
from dataclasses import dataclass
from typing import Annotated

from fastapi import Depends, Request
from sqlalchemy.ext.asyncio import AsyncSession
from starlette.requests import HTTPConnection

from server.accounts import service as accounts
from server.accounts.models import BrowserSession, Role, User
from server.core.errors import Forbidden, Unauthorized
from server.core.security import PasswordHasher
from server.core.settings import Settings
from server.runtime import Runtime, runtime_of

SESSION_COOKIE = "marsyard_session"
CSRF_HEADER = "X-CSRF-Token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})
_PRINCIPAL_KEY = "marsyard.principal"  # the request's scope: (session, its Principal)


async def get_db_session(request: Request) -> AsyncIterator[AsyncSession]:
    async with runtime_of(request).db.transaction() as session:
        yield session


async def get_settings(request: Request) -> Settings:
    return runtime_of(request).settings


async def get_hasher(request: Request) -> PasswordHasher:
    return runtime_of(request).hasher


async def get_runtime(request: Request) -> Runtime:
    return runtime_of(request)


# scope="function": commit before the response is sent, so a 2xx means it is stored
SessionDep = Annotated[AsyncSession, Depends(get_db_session, scope="function")]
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
    header = connection.headers.get("authorization", "")
    scheme, _, value = header.partition(" ")
    if scheme.lower() == "bearer" and value.strip():
        return value.strip()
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


# each of these depends on the session itself, not on one another: a level of dependencies
# less for FastAPI to solve on every request
async def get_principal(request: Request, session: SessionDep) -> Principal:
    return await resolve_principal(request, session)


CurrentPrincipal = Annotated[Principal, Depends(get_principal)]


async def get_current_user(request: Request, session: SessionDep) -> User:
    return (await resolve_principal(request, session)).user


CurrentUser = Annotated[User, Depends(get_current_user)]


async def get_current_teacher(request: Request, session: SessionDep) -> User:
    user = (await resolve_principal(request, session)).user
    if user.role not in (Role.teacher, Role.admin):
        raise Forbidden("Teachers and admins only")
    return user


async def get_current_admin(request: Request, session: SessionDep) -> User:
    user = (await resolve_principal(request, session)).user
    if user.role is not Role.admin:
        raise Forbidden("Admins only")
    return user


CurrentTeacher = Annotated[User, Depends(get_current_teacher)]
CurrentAdmin = Annotated[User, Depends(get_current_admin)]
