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
from server.accounts.credential_cache import CredentialCache
from server.accounts.models import ApiToken, BrowserSession, Role, User
from server.core.errors import Forbidden, Unauthorized
from server.core.security import PasswordHasher
from server.core.settings import Settings
from server.runtime import Runtime, runtime_of

SESSION_COOKIE = "marsyard_session"
CSRF_HEADER = "X-CSRF-Token"
SAFE_METHODS = frozenset({"GET", "HEAD", "OPTIONS"})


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
    """Who is calling, and by which credential.

    Both are read in a unit of work of their own (or come from the credential cache), so
    they are detached: a handler that changes them adds them to its session first."""

    user: User
    credential: BrowserSession | ApiToken

    @property
    def via_cookie(self) -> bool:
        return isinstance(self.credential, BrowserSession)


def bearer_token(connection: HTTPConnection) -> str | None:
    """The token of an `Authorization: Bearer ...` header (requests and websockets)."""
    header = connection.headers.get("authorization", "")
    scheme, _, value = header.partition(" ")
    if scheme.lower() == "bearer" and value.strip():
        return value.strip()
    return None


def _presented(request: Request) -> tuple[str | None, str | None]:
    """The (bearer token, session cookie) a request names its caller by: a bearer token
    wins, and then the cookie is not looked at."""
    token = bearer_token(request)
    if token is not None:
        return token, None
    return None, request.cookies.get(SESSION_COOKIE) or None


async def resolve_principal(request: Request) -> Principal:
    """Who is calling (resolved once per request). `get_principal` and `get_current_user`
    call this rather than depend on each other: each level of dependencies costs a request
    more than a cached credential does."""
    principal: Principal | None = getattr(request.state, "principal", None)
    if principal is None:
        principal = request.state.principal = await _resolve_principal(request)
    return principal


async def _resolve_principal(request: Request) -> Principal:
    runtime = runtime_of(request)
    settings, db = runtime.settings, runtime.db
    token, cookie = _presented(request)
    if token is None and cookie is None:
        raise Unauthorized()
    # reads may be answered from the credential cache; a change always reads the rows afresh
    safe = request.method in SAFE_METHODS
    cache: CredentialCache | None = runtime.credential_cache if safe else None
    if token is not None:
        return Principal(*await accounts.lookup_api_token(db, cache, token))
    assert cookie is not None
    user, browser_session = await accounts.lookup_browser_session(db, cache, settings, cookie)
    if not safe:
        accounts.check_csrf(browser_session, request.headers.get(CSRF_HEADER))
    return Principal(user, browser_session)


def cached_principal(request: Request) -> Principal | None:
    """The caller of a read from the credential cache alone, or None when the cache cannot
    answer (no credential, unknown, expired, revoked): then `resolve_principal` must, with
    its 401. For reads answered before routing (`server.core.fast_reads`)."""
    if request.method not in SAFE_METHODS:
        return None
    runtime = runtime_of(request)
    cache, db = runtime.credential_cache, runtime.db
    token, cookie = _presented(request)
    if token is not None:
        found = accounts.lookup_api_token_cached(db, cache, token)
        return None if found is None else Principal(*found)
    if cookie is None:
        return None
    in_session = accounts.lookup_browser_session_cached(db, cache, runtime.settings, cookie)
    return None if in_session is None else Principal(*in_session)


async def get_principal(request: Request) -> Principal:
    return await resolve_principal(request)


CurrentPrincipal = Annotated[Principal, Depends(get_principal)]


async def get_current_user(request: Request) -> User:
    return (await resolve_principal(request)).user


CurrentUser = Annotated[User, Depends(get_current_user)]


async def get_current_teacher(user: CurrentUser) -> User:
    if user.role not in (Role.teacher, Role.admin):
        raise Forbidden("Teachers and admins only")
    return user


async def get_current_admin(user: CurrentUser) -> User:
    if user.role is not Role.admin:
        raise Forbidden("Admins only")
    return user


CurrentTeacher = Annotated[User, Depends(get_current_teacher)]
CurrentAdmin = Annotated[User, Depends(get_current_admin)]
