"""Queries of the accounts domain."""

from __future__ import annotations

import datetime as dt
from functools import cache
from typing import Any, NamedTuple

from sqlalchemy import Integer, Select, bindparam, delete, func, inspect, select
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm.attributes import instance_state

from server.accounts.models import ApiToken, BrowserSession, LoginFailure, School, User
from server.core.pagination import (
    PageRows,
    count_of,
    enum_as_text,
    fetch_page,
    paged,
    read_page,
)
from server.core.unit_of_work import read_values


async def get_user(session: AsyncSession, user_id: int) -> User | None:
    return await session.get(User, user_id)


async def get_user_by_username(session: AsyncSession, username: str) -> User | None:
    return await session.scalar(select(User).where(User.username == username))


# what a list of users shows (never the password's hash)
USER_LIST_COLUMNS = (
    User.id,
    User.username,
    User.display_name,
    enum_as_text(User.role),
    User.school_id,
    User.is_active,
    User.may_own_rovers,
    User.created_at,
)


# the statements of `list_users`, built once for each filter and bound at each call
@cache
def _users(by_school: bool, by_id: bool) -> tuple[Select[*tuple[Any, ...]], Select[int]]:
    query = select(*USER_LIST_COLUMNS)
    if by_school:
        query = query.where(User.school_id == bindparam("school_id", type_=Integer))
    if by_id:
        query = query.where(User.id == bindparam("only_id", type_=Integer))
    return paged(query.order_by(User.id)), count_of(query)


async def list_users(
    session: AsyncSession, *, school_id: int | None, only_id: int | None, offset: int, limit: int
) -> tuple[PageRows, int]:
    """A page of users as rows of `USER_LIST_COLUMNS`: of `school_id`, or only `only_id`."""
    page, count = _users(school_id is not None, only_id is not None)
    params = {"school_id": school_id, "only_id": only_id}
    return await read_page(session, page, count, params, offset=offset, limit=limit)


async def get_school(session: AsyncSession, school_id: int) -> School | None:
    return await session.get(School, school_id)


async def get_school_by_name(session: AsyncSession, name: str) -> School | None:
    return await session.scalar(select(School).where(School.name == name))


async def list_schools(
    session: AsyncSession, *, only_id: int | None, offset: int, limit: int
) -> tuple[list[School], int]:
    query = select(School)
    if only_id is not None:
        query = query.where(School.id == only_id)
    return await fetch_page(session, query.order_by(School.id), offset=offset, limit=limit)


# a credential and its user, looked up by every authenticated request (in its own session):
# Core statements built once, bound to the digest at each call, whose rows skip the ORM's
# loading (which cost more than the query); the user becomes a detached `User` (`detached_user`)
_USERS = User.__table__
_USER_COLUMNS = tuple(column.key for column in _USERS.columns)
_USER_MANAGER = inspect(User).class_manager
_USER_MAPPER = inspect(User)
_BROWSER_SESSION_COLUMNS = (
    BrowserSession.id,
    BrowserSession.csrf_token,
    BrowserSession.auth_version,
    BrowserSession.created_at,
    BrowserSession.last_seen_at,
    BrowserSession.revoked_at,
)
_API_TOKEN_COLUMNS = (
    ApiToken.id,
    ApiToken.auth_version,
    ApiToken.expires_at,
    ApiToken.revoked_at,
)
_BROWSER_SESSION_WITH_USER = (
    select(*_BROWSER_SESSION_COLUMNS, *_USERS.columns)
    .join_from(BrowserSession, _USERS, _USERS.c.id == BrowserSession.user_id)
    .where(BrowserSession.token_hash == bindparam("token_hash"))
)
_API_TOKEN_WITH_USER = (
    select(*_API_TOKEN_COLUMNS, *_USERS.columns)
    .join_from(ApiToken, _USERS, _USERS.c.id == ApiToken.user_id)
    .where(ApiToken.token_hash == bindparam("token_hash"))
)


class CredentialRow(NamedTuple):
    """A credential as a request's lookup reads it: what decides whether it still holds.
    (Immutable as a tuple: a frozen dataclass sets each field through `object.__setattr__`,
    three times the cost, on every authenticated request.)"""

    id: int
    auth_version: int
    revoked_at: dt.datetime | None
    expires_at: dt.datetime | None = None  # bearer tokens
    created_at: dt.datetime | None = None  # browser sessions, and these two
    last_seen_at: dt.datetime | None = None
    csrf_token: str = ""


# a user as a credential's lookup reads it: the columns of `users` in table order
UserValues = tuple[Any, ...]


def detached_user(values: UserValues) -> User:
    """A detached `User` of `values`: loaded as a query would load it (no pending changes;
    `session.get` in the same session reads it afresh)."""
    # (not User(**values): its instrumented constructor records each value as a change,
    # which make_transient_to_detached then forgets; three times dearer than this. Nor
    # make_transient_to_detached itself: a fresh state has nothing to commit, and what it
    # adds, marking the relationships not loaded as expired, a loaded object does without;
    # the identity key, the one thing that makes it detached, is set here. A tenth of a
    # read's time, on every authenticated request)
    user: User = _USER_MANAGER.new_instance()
    user.__dict__.update(zip(_USER_COLUMNS, values, strict=True))
    instance_state(user).key = _USER_MAPPER.identity_key_from_primary_key((user.__dict__["id"],))
    return user


async def get_browser_session_with_user(
    session: AsyncSession, token_hash: str
) -> tuple[CredentialRow, UserValues] | None:
    """The session and its user in one round trip, in `session`'s transaction."""
    rows = await read_values(session, _BROWSER_SESSION_WITH_USER, {"token_hash": token_hash})
    if not rows:
        return None
    row = rows[0]
    n = len(_BROWSER_SESSION_COLUMNS)
    id_, csrf, version, created, seen, revoked = row[:n]
    credential = CredentialRow(
        id_, version, revoked, created_at=created, last_seen_at=seen, csrf_token=csrf
    )
    return credential, row[n:]


async def get_api_token_with_user(
    session: AsyncSession, token_hash: str
) -> tuple[CredentialRow, UserValues] | None:
    """The token and its user in one round trip, in `session`'s transaction."""
    rows = await read_values(session, _API_TOKEN_WITH_USER, {"token_hash": token_hash})
    if not rows:
        return None
    row = rows[0]
    n = len(_API_TOKEN_COLUMNS)
    id_, version, expires, revoked = row[:n]
    return CredentialRow(id_, version, revoked, expires_at=expires), row[n:]


async def get_browser_session(session: AsyncSession, session_id: int) -> BrowserSession | None:
    return await session.get(BrowserSession, session_id)


async def get_api_token(session: AsyncSession, token_id: int) -> ApiToken | None:
    return await session.get(ApiToken, token_id)


async def recent_failures(
    session: AsyncSession, username: str, since: dt.datetime, remote_addr: str | None = None
) -> tuple[int, dt.datetime | None]:
    """How many failed logins of `username` since `since` (from `remote_addr`, or from any
    address), and the latest one's time."""
    query = select(func.count(LoginFailure.id), func.max(LoginFailure.at)).where(
        LoginFailure.username == username, LoginFailure.at >= since
    )
    if remote_addr is not None:
        query = query.where(LoginFailure.remote_addr == remote_addr)
    count, latest = (await session.execute(query)).one()
    if latest is not None and latest.tzinfo is None:
        latest = latest.replace(tzinfo=dt.UTC)
    return int(count), latest


async def clear_failures(session: AsyncSession, username: str, remote_addr: str) -> None:
    """After a login from `remote_addr`: its own failures go, those of other addresses stay."""
    await session.execute(
        delete(LoginFailure).where(
            LoginFailure.username == username, LoginFailure.remote_addr == remote_addr
        )
    )


async def prune_failures(session: AsyncSession, before: dt.datetime) -> None:
    await session.execute(delete(LoginFailure).where(LoginFailure.at < before))


async def has_history(session: AsyncSession, user_id: int) -> bool:
    """Whether the user has runs or sent messages on a link (what deleting would erase)."""
    from server.link.models import LinkMessage  # the domains above accounts, read only here
    from server.runs.models import Run

    for model in (Run, LinkMessage):
        found = await session.scalar(select(model.id).where(model.user_id == user_id).limit(1))
        if found is not None:
            return True
    return False
