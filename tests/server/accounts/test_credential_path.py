"""The credential every request reads (a row, below the ORM): whatever path changed its user
or the credential itself, the next request is refused or sees the change; and what the
lookup writes (a session's last-seen time, an outlived session revoked) is stored."""

from __future__ import annotations

import datetime as dt

import httpx
import pytest
from fastapi import FastAPI
from sqlalchemy import select, update

from server.accounts import service as accounts_service
from server.accounts.models import ApiToken, BrowserSession, User
from server.accounts.service import LAST_SEEN_RESOLUTION
from server.core.change_counters import CREDENTIALS
from server.core.database import Database
from server.deps import SESSION_COOKIE
from server.runtime import runtime_of
from tests.server.conftest import Actor, MakeActor, statements_run

pytestmark = pytest.mark.backends


async def _log_in(client: httpx.AsyncClient, actor: Actor) -> None:
    reply = await client.post(
        "/api/auth/login", json={"username": actor.user.username, "password": actor.password}
    )
    assert reply.status_code == 200, reply.text


async def _change_user_elsewhere(app: FastAPI, user_id: int, **values: object) -> None:
    """Change the user through a `Database` of its own on the same database, as the command
    line does (its commits are never seen by this app's change collector)."""
    other = Database(runtime_of(app).settings.resolved_database_url)
    try:
        async with other.transaction() as session:
            user = await session.get(User, user_id)
            assert user is not None
            for key, value in values.items():
                setattr(user, key, value)
    finally:
        await other.dispose()


@pytest.mark.parametrize("by", ["token", "cookie"])
@pytest.mark.parametrize("path", ["/api/me", "/api/missions", "/api/classes", "/api/runs"])
async def test_a_user_deactivated_by_another_database_is_refused_by_the_next_request(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor, by: str, path: str
) -> None:
    student = await make_actor("student")
    headers = student.headers if by == "token" else {}
    if by == "cookie":
        await _log_in(client, student)
    assert (await client.get(path, headers=headers)).status_code == 200
    # (a deactivation bumps auth_version too; is_active alone must be enough to refuse)
    await _change_user_elsewhere(app, student.id, is_active=False)
    assert (await client.get(path, headers=headers)).status_code == 401


@pytest.mark.parametrize("change", ["expired", "revoked"])
async def test_a_token_expired_or_revoked_since_the_last_request_is_refused(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor, change: str
) -> None:
    student = await make_actor("student")
    assert (await client.get("/api/me", headers=student.headers)).status_code == 200
    now = dt.datetime.now(dt.UTC)
    values = {"expires_at": now - dt.timedelta(seconds=1)} if change == "expired" else {}
    values |= {"revoked_at": now} if change == "revoked" else {}
    async with runtime_of(app).db.transaction() as session:
        await session.execute(update(ApiToken).values(**values))
    assert (await client.get("/api/me", headers=student.headers)).status_code == 401


async def test_a_change_made_elsewhere_is_seen_by_the_next_request(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    assert (await client.get("/api/me", headers=teacher.headers)).json()["display_name"] != "Ada"
    await _change_user_elsewhere(app, teacher.id, display_name="Ada", may_own_rovers=True)
    me = (await client.get("/api/me", headers=teacher.headers)).json()
    assert me["display_name"] == "Ada" and me["may_own_rovers"] is True


async def test_the_caller_changing_themself_sees_the_change_in_the_same_request(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    """The request's user is a detached copy: the handler's own read of the same user is
    the one it changes and answers with."""
    student = await make_actor("student")
    renamed = await client.patch(
        f"/api/users/{student.id}", json={"display_name": "Grace"}, headers=student.headers
    )
    assert renamed.status_code == 200 and renamed.json()["display_name"] == "Grace"
    assert (await client.get("/api/me", headers=student.headers)).json()["display_name"] == "Grace"


async def _stored_session(app: FastAPI) -> BrowserSession:
    async with runtime_of(app).db.transaction() as session:
        stored = (await session.scalars(select(BrowserSession))).one()
        session.expunge(stored)
        return stored


async def test_a_cookie_request_writes_last_seen_once_it_is_stale(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    await _log_in(client, student)
    stale = dt.datetime.now(dt.UTC) - LAST_SEEN_RESOLUTION - dt.timedelta(seconds=5)
    async with runtime_of(app).db.transaction() as session:
        await session.execute(update(BrowserSession).values(last_seen_at=stale))
    assert (await client.get("/api/me")).status_code == 200
    seen = (await _stored_session(app)).last_seen_at
    assert seen > stale + LAST_SEEN_RESOLUTION
    # a fresh one is not written again on every request
    assert (await client.get("/api/me")).status_code == 200
    assert (await _stored_session(app)).last_seen_at == seen


async def test_an_outlived_cookie_is_refused_and_stored_revoked(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    await _log_in(client, student)
    cookie = client.cookies.get(SESSION_COOKIE)
    old = dt.datetime.now(dt.UTC) - dt.timedelta(days=2)
    async with runtime_of(app).db.transaction() as session:
        await session.execute(update(BrowserSession).values(created_at=old, last_seen_at=old))
    assert (await client.get("/api/me")).status_code == 401
    assert (await _stored_session(app)).revoked_at is not None
    client.cookies.set(SESSION_COOKIE, str(cookie))
    assert (await client.get("/api/me")).status_code == 401


def _reads_credential(seen: list[str]) -> bool:
    return any("FROM api_tokens" in sql or "FROM browser_sessions" in sql for sql in seen)


@pytest.mark.parametrize("by", ["token", "cookie"])
async def test_a_credential_is_read_once_until_the_database_says_it_changed(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor, by: str
) -> None:
    """The second request answers from the database's cache (its change counters read, not
    the credential); a change by another writer is read on the next request, and kept."""
    student = await make_actor("student")
    headers = student.headers if by == "token" else {}
    if by == "cookie":
        await _log_in(client, student)
    assert (await client.get("/api/me", headers=headers)).status_code == 200
    with statements_run(app) as seen:
        assert (await client.get("/api/me", headers=headers)).status_code == 200
    assert seen and not _reads_credential(seen), seen
    assert runtime_of(app).db.cache.size_of(CREDENTIALS) == 1
    await _change_user_elsewhere(app, student.id, display_name="Ada")
    with statements_run(app) as seen:
        assert (await client.get("/api/me", headers=headers)).json()["display_name"] == "Ada"
    assert _reads_credential(seen), seen
    with statements_run(app) as seen:
        assert (await client.get("/api/me", headers=headers)).json()["display_name"] == "Ada"
    assert not _reads_credential(seen), seen


async def test_a_kept_session_still_writes_its_last_seen_time_and_keeps_the_new_one(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A kept session whose last-seen time is stale is read and written again (a
    last-seen time ticks no counter: it is kept as written), then answered from the cache."""
    student = await make_actor("student")
    await _log_in(client, student)
    assert (await client.get("/api/me")).status_code == 200  # kept
    later = dt.datetime.now(dt.UTC) + LAST_SEEN_RESOLUTION + dt.timedelta(seconds=5)
    monkeypatch.setattr(accounts_service, "_now", lambda: later)
    with statements_run(app) as seen:
        assert (await client.get("/api/me")).status_code == 200
    assert _reads_credential(seen), seen
    assert (await _stored_session(app)).last_seen_at == later
    with statements_run(app) as seen:
        assert (await client.get("/api/me")).status_code == 200
    assert not _reads_credential(seen) and not any("UPDATE" in sql for sql in seen), seen


async def test_a_session_revoked_by_another_writer_is_refused_by_the_next_request(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    await _log_in(client, student)
    assert (await client.get("/api/me")).status_code == 200
    assert (await client.get("/api/me")).status_code == 200  # from the cache
    other = Database(runtime_of(app).settings.resolved_database_url)
    try:
        async with other.transaction() as session:
            await session.execute(update(BrowserSession).values(revoked_at=dt.datetime.now(dt.UTC)))
    finally:
        await other.dispose()
    assert (await client.get("/api/me")).status_code == 401
