"""One request, one session: the caller's credential is read in the request's own unit of
work, so a logout, a role or password change, a deactivation or a deletion is refused by the
next request, whoever made it (this server, the command line, another process); and a commit
that ends a credential tells `Revocations` (the open sockets), whichever path stored it."""

from __future__ import annotations

import datetime as dt
from collections.abc import Iterator
from contextlib import contextmanager
from typing import Any

import httpx
import pytest
from fastapi import FastAPI
from sqlalchemy import event, select

from server.accounts.models import BrowserSession, User
from server.deps import CSRF_HEADER, SESSION_COOKIE
from server.runtime import runtime_of
from tests.server.conftest import MakeActor, revoke_tokens_elsewhere, write_elsewhere


async def test_logout_is_final_at_once_for_a_token(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    assert (await client.get("/api/me", headers=teacher.headers)).status_code == 200
    assert (await client.post("/api/auth/logout", headers=teacher.headers)).status_code == 204
    assert (await client.get("/api/me", headers=teacher.headers)).status_code == 401


async def test_logout_is_final_at_once_for_a_cookie(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    login = await client.post(
        "/api/auth/login", json={"username": student.user.username, "password": student.password}
    )
    csrf, cookie = login.json()["csrf_token"], client.cookies.get(SESSION_COOKIE)
    assert cookie
    assert (await client.get("/api/missions")).status_code == 200
    assert (await client.post("/api/auth/logout", headers={CSRF_HEADER: csrf})).status_code == 204
    client.cookies.set(SESSION_COOKIE, cookie)
    assert (await client.get("/api/missions")).status_code == 401


@pytest.mark.parametrize(
    "change",
    [{"role": "observer"}, {"is_active": False}, {"password": "an-entirely-new-one"}],
    ids=["role", "deactivation", "password"],
)
async def test_a_change_to_the_user_refuses_their_credentials_at_once(
    client: httpx.AsyncClient, make_actor: MakeActor, change: dict[str, Any]
) -> None:
    admin = await make_actor("admin")
    student = await make_actor("student")
    assert (await client.get("/api/missions", headers=student.headers)).status_code == 200
    changed = await client.patch(f"/api/users/{student.id}", json=change, headers=admin.headers)
    assert changed.status_code == 200, changed.text
    assert (await client.get("/api/missions", headers=student.headers)).status_code == 401


async def test_a_deleted_user_is_refused_at_once(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    student = await make_actor("student")
    assert (await client.get("/api/me", headers=student.headers)).status_code == 200
    gone = await client.delete(f"/api/users/{student.id}", headers=teacher.headers)
    assert gone.status_code == 204
    assert (await client.get("/api/me", headers=student.headers)).status_code == 401


async def test_a_changed_display_name_shows_in_the_next_read(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    assert (await client.get("/api/me", headers=student.headers)).status_code == 200
    renamed = await client.patch(
        f"/api/users/{student.id}", json={"display_name": "Ada"}, headers=student.headers
    )
    assert renamed.status_code == 200
    assert (await client.get("/api/me", headers=student.headers)).json()["display_name"] == "Ada"


@pytest.mark.parametrize("path", ["/api/me", "/api/missions", "/api/classes"])
async def test_a_revocation_made_by_another_process_is_refused_by_the_next_read(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor, path: str
) -> None:
    teacher = await make_actor("teacher")
    assert (await client.get(path, headers=teacher.headers)).status_code == 200
    revoke_tokens_elsewhere(app, teacher.id)
    assert (await client.get(path, headers=teacher.headers)).status_code == 401


async def test_a_deactivation_by_another_process_ends_a_cookie_at_once(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    login = await client.post(
        "/api/auth/login", json={"username": student.user.username, "password": student.password}
    )
    assert login.status_code == 200
    assert (await client.get("/api/me")).status_code == 200
    write_elsewhere(app, "UPDATE users SET is_active = 0 WHERE id = ?", student.id)
    assert (await client.get("/api/me")).status_code == 401


@contextmanager
def statements(app: FastAPI) -> Iterator[list[tuple[object, str]]]:
    """(the connection, the statement) of each statement `app` runs inside the block."""
    ran: list[tuple[object, str]] = []

    def note(connection: object, _cursor: object, statement: str, *_args: object) -> None:
        ran.append((connection, statement))

    engine = runtime_of(app).db.engine.sync_engine
    event.listen(engine, "before_cursor_execute", note)
    try:
        yield ran
    finally:
        event.remove(engine, "before_cursor_execute", note)


@pytest.mark.parametrize(
    ("path", "table"),
    [("/api/missions", "missions"), ("/api/runs", "runs"), ("/api/classes", "classes")],
)
async def test_a_read_is_one_unit_of_work_with_its_credential(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor, path: str, table: str
) -> None:
    student = await make_actor("student")
    with statements(app) as ran:
        assert (await client.get(path, headers=student.headers)).status_code == 200
    # (the app's own background work may run statements meanwhile, on other connections)
    lookups = [conn for conn, sql in ran if "FROM api_tokens" in sql]
    answers = [conn for conn, sql in ran if f"FROM {table}" in sql and "api_tokens" not in sql]
    assert len(lookups) == 1 and answers
    assert all(conn is lookups[0] for conn in answers), "read in separate sessions"


async def test_a_garbage_token_is_refused(client: httpx.AsyncClient) -> None:
    reply = await client.get("/api/me", headers={"Authorization": "Bearer nothing-at-all"})
    assert reply.status_code == 401


@contextmanager
def revoked(app: FastAPI, user_id: int) -> Iterator[list[int]]:
    """How often `user_id`'s revocation listeners are told inside the block."""
    told: list[int] = []
    unsubscribe = runtime_of(app).revocations.subscribe(user_id, lambda: told.append(user_id))
    try:
        yield told
    finally:
        unsubscribe()


async def test_a_commit_that_ends_a_credential_tells_revocations_whatever_stored_it(
    app: FastAPI, make_actor: MakeActor
) -> None:
    """Not a router: a plain unit of work (as a service or the bulk import runs) that
    deactivates a user tells their sockets, after the commit, with nothing to remember."""
    student = await make_actor("student")
    with revoked(app, student.id) as told:
        async with runtime_of(app).db.transaction() as session:
            user = await session.get(User, student.id)
            assert user is not None
            user.is_active = False
            await session.flush()
            assert told == [], "told before the change was stored"
        assert told == [student.id]


async def test_a_rolled_back_change_tells_nobody(app: FastAPI, make_actor: MakeActor) -> None:
    student = await make_actor("student")
    with revoked(app, student.id) as told:
        with pytest.raises(RuntimeError):
            async with runtime_of(app).db.transaction() as session:
                user = await session.get(User, student.id)
                assert user is not None
                user.auth_version += 1
                await session.flush()
                raise RuntimeError("the request failed")
        assert told == []


async def test_a_logout_tells_revocations_and_a_renaming_does_not(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    with revoked(app, student.id) as told:
        renamed = await client.patch(
            f"/api/users/{student.id}", json={"display_name": "Ada"}, headers=student.headers
        )
        assert renamed.status_code == 200 and told == []
        assert (await client.post("/api/auth/logout", headers=student.headers)).status_code == 204
        assert told == [student.id]


async def test_a_cookie_noting_its_last_seen_time_revokes_nothing(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    login = await client.post(
        "/api/auth/login", json={"username": student.user.username, "password": student.password}
    )
    assert login.status_code == 200
    long_ago = dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5)
    async with runtime_of(app).db.transaction() as session:
        for browser_session in await session.scalars(
            select(BrowserSession).where(BrowserSession.user_id == student.id)
        ):
            browser_session.last_seen_at = long_ago
    with revoked(app, student.id) as told:
        assert (await client.get("/api/me")).status_code == 200
    async with runtime_of(app).db.transaction() as session:
        seen = await session.scalars(
            select(BrowserSession.last_seen_at).where(BrowserSession.user_id == student.id)
        )
        assert all(at > long_ago for at in seen), "the read did not note its last-seen time"
    assert told == []
