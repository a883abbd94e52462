"""Rules of the accounts domain: who may create, see and change whom; logins and sessions."""

from __future__ import annotations

import datetime as dt
from dataclasses import dataclass
from typing import Any, NamedTuple

from sqlalchemy.exc import IntegrityError
from sqlalchemy.ext.asyncio import AsyncSession

from server.accounts import repository
from server.accounts.errors import (
    InvalidCredentials,
    LoginThrottled,
    SchoolNameTaken,
    SchoolNotFound,
    SessionExpired,
    UsernameTaken,
    UserNotFound,
)
from server.accounts.models import ApiToken, BrowserSession, LoginFailure, Role, School, User
from server.accounts.repository import CredentialRow
from server.accounts.schemas import SchoolCreate, UserCreate, UserUpdate
from server.core.change_counters import CREDENTIALS, Counters
from server.core.errors import Forbidden
from server.core.pagination import PageRows
from server.core.read_cache import ReadCache, cache_of
from server.core.security import PasswordHasher, new_token, same_secret, token_digest
from server.core.settings import Settings
from server.core.unit_of_work import after_commit

# a teacher manages these roles in their own school; only admins make teachers and admins
TEACHER_MANAGED_ROLES = frozenset({Role.student, Role.observer})
# at most this long between two writes of a session's last-seen time
LAST_SEEN_RESOLUTION = dt.timedelta(seconds=30)
MAX_BACKOFF_S = 15 * 60


@dataclass(frozen=True, slots=True)
class Credential:
    """The credential a request came with, as its lookup read it (a row, not an ORM object:
    every request reads one): a browser session or a bearer token, by id."""

    kind: type[BrowserSession] | type[ApiToken]
    id: int
    csrf_token: str = ""  # browser sessions


def _now() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


# --- who may do what -------------------------------------------------------------------


def can_see_user(actor: User, target: User) -> bool:
    if actor.role is Role.admin:
        return True
    if actor.role is Role.teacher:
        return target.school_id == actor.school_id
    return target.id == actor.id


def can_manage_user(actor: User, target: User) -> bool:
    """Manage: change role, activation, rover rights; reset the password; delete."""
    if actor.role is Role.admin:
        return True
    return (
        actor.role is Role.teacher
        and target.school_id == actor.school_id
        and target.role in TEACHER_MANAGED_ROLES
    )


# --- logins ----------------------------------------------------------------------------


def _backoff_s(failures: int, settings: Settings) -> float:
    """Seconds to wait after `failures` recent failures: doubling past the free ones."""
    extra = failures - settings.login_failures_before_backoff
    if extra < 0:
        return 0.0
    return min(settings.login_backoff_base_s * 2.0**extra, MAX_BACKOFF_S)


def _waiting(
    failures: int, latest: dt.datetime | None, now: dt.datetime, settings: Settings
) -> float:
    """Seconds still to wait after `failures` recent failures, the latest at `latest`."""
    if latest is None:
        return 0.0
    if failures >= settings.login_failures_per_hour:
        return 3600 - (now - latest).total_seconds()
    return _backoff_s(failures, settings) - (now - latest).total_seconds()


async def check_login_allowed(
    session: AsyncSession, settings: Settings, username: str, remote_addr: str = ""
) -> None:
    """Throttling per account and address (OWASP's authentication cheat sheet): an address
    guessing an account's password backs off (and stops for the hour past the hourly cap);
    once the account as a whole is being guessed, every address that has failed on it waits
    the account's back-off too. An address that has not failed on the account is never
    refused: nobody can lock a student out by guessing wrong, and a class behind one school
    address is not blocked by one student's typos."""
    now = _now()
    hour_ago = now - dt.timedelta(hours=1)
    here, latest_here = await repository.recent_failures(session, username, hour_ago, remote_addr)
    if here == 0:
        return
    wait = _waiting(here, latest_here, now, settings)
    if here < settings.login_failures_per_hour:
        everywhere, latest = await repository.recent_failures(session, username, hour_ago)
        wait = max(
            wait,
            _waiting(min(everywhere, settings.login_failures_per_hour - 1), latest, now, settings),
        )
    if wait > 0:
        raise LoginThrottled(headers={"Retry-After": str(max(1, round(wait + 0.5)))})


async def authenticate(
    session: AsyncSession,
    hasher: PasswordHasher,
    settings: Settings,
    username: str,
    password: str,
    remote_addr: str = "",
) -> User:
    await check_login_allowed(session, settings, username, remote_addr[:64])
    user = await repository.get_user_by_username(session, username)
    valid = await hasher.verify(user.password_hash if user else None, password)
    if user is None or not valid or not user.is_active:
        session.add(LoginFailure(username=username, remote_addr=remote_addr[:64]))
        await session.flush()
        raise InvalidCredentials()
    await repository.clear_failures(session, username, remote_addr[:64])
    return user


async def open_browser_session(session: AsyncSession, user: User) -> tuple[str, BrowserSession]:
    raw = new_token()
    browser_session = BrowserSession(
        token_hash=token_digest(raw),
        user_id=user.id,
        csrf_token=new_token(24),
        auth_version=user.auth_version,
    )
    session.add(browser_session)
    await session.flush()
    return raw, browser_session


def _outlived(settings: Settings, credential: CredentialRow, now: dt.datetime) -> bool:
    """A browser session past the idle or the absolute limit."""
    assert credential.last_seen_at is not None and credential.created_at is not None
    idle = now - credential.last_seen_at
    age = now - credential.created_at
    return (
        idle.total_seconds() > settings.session_idle_s
        or age.total_seconds() > settings.session_absolute_s
    )


def _still_the_users(credential: CredentialRow, user: User) -> bool:
    """The user is active and has not changed role or password since `credential` was made."""
    return user.is_active and user.auth_version == credential.auth_version


async def resolve_browser_session(
    session: AsyncSession, settings: Settings, raw: str
) -> tuple[User, Credential]:
    """The user behind a session cookie, read in `session` (one query, or the change counters
    when the database's cache holds the session; the user is detached, see
    `repository.get_browser_session_with_user`); its last-seen time is written at most every
    `LAST_SEEN_RESOLUTION`, and one past its limits is marked revoked."""
    now = _now()
    key = ("session", token_digest(raw))
    cache, counters, kept = await _kept(session, key)
    if kept is not None:
        row, user = kept.credential, repository.detached_user(kept.user)
        if _session_answers(settings, row, user, now):
            return user, Credential(BrowserSession, row.id, row.csrf_token)
    found = await repository.get_browser_session_with_user(session, key[1])
    if found is None or found[0].revoked_at is not None:
        raise SessionExpired()
    row, values = found
    user = repository.detached_user(values)
    if _outlived(settings, row, now):
        await _mark_browser_session(session, row.id, revoked_at=now)
        raise SessionExpired()
    if not _still_the_users(row, user):
        raise SessionExpired()
    assert row.last_seen_at is not None
    if now - row.last_seen_at > LAST_SEEN_RESOLUTION:
        await _mark_browser_session(session, row.id, last_seen_at=now)
        row = row._replace(last_seen_at=now)
        if cache is not None:  # as it is once this unit of work has written it
            seen = Kept(row, values)
            after_commit(session, lambda: _keep(cache, key, counters, seen, replace=True))
    elif cache is not None:
        _keep(cache, key, counters, Kept(row, values))
    return user, Credential(BrowserSession, row.id, row.csrf_token)


def _session_answers(settings: Settings, row: CredentialRow, user: User, now: dt.datetime) -> bool:
    """A kept session holds and needs nothing written (its last-seen time is recent)."""
    assert row.last_seen_at is not None
    return (
        row.revoked_at is None
        and not _outlived(settings, row, now)
        and _still_the_users(row, user)
        and now - row.last_seen_at <= LAST_SEEN_RESOLUTION
    )


class Kept(NamedTuple):
    """A credential found valid, as `ReadCache` keeps it: its row and its user's columns."""

    credential: CredentialRow
    user: repository.UserValues


async def _kept(
    session: AsyncSession, key: tuple[str, str]
) -> tuple[ReadCache | None, Counters | None, Kept | None]:
    """The database's cache, the unit's counters and what is kept of `key`, if anything."""
    cache = cache_of(session)
    if cache is None:
        return None, None, None
    counters = await cache.counters(session)
    return cache, counters, cache.get(CREDENTIALS, key, counters)


def _keep(
    cache: ReadCache,
    key: tuple[str, str],
    counters: Counters | None,
    kept: Kept,
    *,
    replace: bool = False,
) -> None:
    user_id = kept.user[_USER_ID]
    cache.keep(CREDENTIALS, key, counters, kept, owner=user_id, replace=replace)


_USER_ID = 0  # the place of `users.id` in UserValues (table order)


async def _mark_browser_session(session: AsyncSession, session_id: int, **values: Any) -> None:
    """Set `values` on the stored browser session, through the ORM (a change the session's
    flush records, as every change to a credential is: `server.accounts.revoking`)."""
    browser_session = await repository.get_browser_session(session, session_id)
    if browser_session is not None:
        for key, value in values.items():
            setattr(browser_session, key, value)


def check_csrf(credential: Credential, header_value: str | None) -> None:
    if not header_value or not same_secret(header_value, credential.csrf_token):
        raise Forbidden("Missing or wrong CSRF token (send the X-CSRF-Token header)")


async def issue_api_token(session: AsyncSession, settings: Settings, user: User) -> str:
    raw = new_token()
    session.add(
        ApiToken(
            token_hash=token_digest(raw),
            user_id=user.id,
            auth_version=user.auth_version,
            expires_at=_now() + dt.timedelta(seconds=settings.bearer_token_ttl_s),
        )
    )
    await session.flush()
    return raw


def _api_token_holds(token: CredentialRow, user: User, now: dt.datetime) -> bool:
    assert token.expires_at is not None
    return token.revoked_at is None and token.expires_at > now and _still_the_users(token, user)


async def resolve_api_token(session: AsyncSession, raw: str) -> tuple[User, Credential]:
    """The user behind a bearer token, read in `session` (one query, or the change counters
    when the database's cache holds the token; the user is detached, see
    `repository.get_api_token_with_user`)."""
    now = _now()
    key = ("token", token_digest(raw))
    cache, counters, kept = await _kept(session, key)
    if kept is not None:
        user = repository.detached_user(kept.user)
        if _api_token_holds(kept.credential, user, now):
            return user, Credential(ApiToken, kept.credential.id)
    found = await repository.get_api_token_with_user(session, key[1])
    if found is None:
        raise SessionExpired("Token expired or revoked")
    row, values = found
    user = repository.detached_user(values)
    if not _api_token_holds(row, user, now):
        raise SessionExpired("Token expired or revoked")
    if cache is not None:
        _keep(cache, key, counters, Kept(row, values))
    return user, Credential(ApiToken, row.id)


def revoke(credential: BrowserSession | ApiToken) -> None:
    credential.revoked_at = _now()


async def revoke_credential(session: AsyncSession, credential: Credential) -> None:
    """Revoke the stored credential (through the ORM: the flush records it, and its sockets
    close, see `server.accounts.revoking`)."""
    if credential.kind is BrowserSession:
        stored: BrowserSession | ApiToken | None = await repository.get_browser_session(
            session, credential.id
        )
    else:
        stored = await repository.get_api_token(session, credential.id)
    if stored is not None:
        revoke(stored)


# --- schools ---------------------------------------------------------------------------


async def create_school(session: AsyncSession, data: SchoolCreate) -> School:
    if await repository.get_school_by_name(session, data.name):
        raise SchoolNameTaken()
    school = School(name=data.name)
    session.add(school)
    await session.flush()
    return school


async def get_visible_school(session: AsyncSession, actor: User, school_id: int) -> School:
    school = await repository.get_school(session, school_id)
    if school is None or (actor.role is not Role.admin and school.id != actor.school_id):
        raise SchoolNotFound()
    return school


async def list_visible_schools(
    session: AsyncSession, actor: User, offset: int, limit: int
) -> tuple[list[School], int]:
    only = None if actor.role is Role.admin else actor.school_id
    return await repository.list_schools(session, only_id=only, offset=offset, limit=limit)


# --- users -----------------------------------------------------------------------------


async def create_user(
    session: AsyncSession, hasher: PasswordHasher, actor: User | None, data: UserCreate
) -> User:
    """`actor` None is the command line, which may create anyone."""
    school_id = data.school_id or (actor.school_id if actor else 1)
    if actor is not None and actor.role is not Role.admin:
        if actor.role is not Role.teacher or data.role not in TEACHER_MANAGED_ROLES:
            raise Forbidden(f"Only an admin may create a user with role {data.role.value}")
        if school_id != actor.school_id:
            raise Forbidden("Teachers create users in their own school only")
    if await repository.get_school(session, school_id) is None:
        raise SchoolNotFound(f"School {school_id} not found")
    if await repository.get_user_by_username(session, data.username):
        raise UsernameTaken()
    user = User(
        school_id=school_id,
        username=data.username,
        display_name=data.display_name or data.username,
        password_hash=await hasher.hash(data.password),
        role=data.role,
        may_own_rovers=data.may_own_rovers,
    )
    session.add(user)
    try:
        await session.flush()
    except IntegrityError as exc:  # a concurrent create of the same name
        raise UsernameTaken() from exc
    return user


async def get_visible_user(session: AsyncSession, actor: User, user_id: int) -> User:
    user = await repository.get_user(session, user_id)
    if user is None or not can_see_user(actor, user):
        raise UserNotFound()
    return user


async def list_visible_users(
    session: AsyncSession, actor: User, offset: int, limit: int
) -> tuple[PageRows, int]:
    """A page of the users `actor` sees, as rows (`repository.USER_LIST_COLUMNS`)."""
    if actor.role is Role.admin:
        return await repository.list_users(
            session, school_id=None, only_id=None, offset=offset, limit=limit
        )
    if actor.role is Role.teacher:
        return await repository.list_users(
            session, school_id=actor.school_id, only_id=None, offset=offset, limit=limit
        )
    return await repository.list_users(
        session, school_id=None, only_id=actor.id, offset=offset, limit=limit
    )


async def update_user(
    session: AsyncSession, hasher: PasswordHasher, actor: User, user_id: int, data: UserUpdate
) -> User:
    user = await get_visible_user(session, actor, user_id)
    changes = data.model_dump(exclude_unset=True)
    is_self = user.id == actor.id
    managing = can_manage_user(actor, user)
    self_fields = {"display_name", "password"}
    if not managing and not (is_self and set(changes) <= self_fields):
        raise Forbidden("You may change only your own display name and password")
    if "role" in changes and changes["role"] is not None and changes["role"] != user.role:
        if actor.role is not Role.admin:
            raise Forbidden("Only an admin may change a role")
        user.role = changes["role"]
        user.auth_version += 1
    if changes.get("display_name") is not None:
        user.display_name = changes["display_name"]
    if changes.get("password") is not None:
        user.password_hash = await hasher.hash(changes["password"])
        user.auth_version += 1
    if changes.get("is_active") is not None and changes["is_active"] != user.is_active:
        user.is_active = changes["is_active"]
        user.auth_version += 1
    if changes.get("may_own_rovers") is not None:
        user.may_own_rovers = changes["may_own_rovers"]
    await session.flush()
    return user


async def delete_user(session: AsyncSession, actor: User, user_id: int) -> None:
    """Deletes a user who has nothing on record; one with runs or sent commands is
    deactivated instead (signed out everywhere, unable to log in, runs kept), never erased."""
    user = await get_visible_user(session, actor, user_id)
    if not can_manage_user(actor, user):
        raise Forbidden("You may not delete this user")
    if user.id == actor.id:
        raise Forbidden("You may not delete yourself")
    if await repository.has_history(session, user.id):
        # their runs and commands are the school's record: keep them, close the account
        user.is_active = False
        user.auth_version += 1
    else:
        await session.delete(user)
    await session.flush()
