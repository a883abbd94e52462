"""Browser sessions: the cookie, CSRF, idle and absolute expiry, logout revocation."""

from __future__ import annotations

import datetime as dt

import httpx
import pytest
from fastapi import FastAPI
from sqlalchemy import update

from server.accounts.models import BrowserSession
from server.deps import CSRF_HEADER, SESSION_COOKIE
from server.runtime import runtime_of
from tests.server.conftest import MakeActor

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends


async def _login(client: httpx.AsyncClient, username: str, password: str) -> str:
    reply = await client.post("/api/auth/login", json={"username": username, "password": password})
    assert reply.status_code == 200, reply.text
    return str(reply.json()["csrf_token"])


async def _age_sessions(app: FastAPI, *, idle: dt.timedelta, age: dt.timedelta) -> None:
    now = dt.datetime.now(dt.UTC)
    async with runtime_of(app).db.transaction() as session:
        await session.execute(
            update(BrowserSession).values(last_seen_at=now - idle, created_at=now - age)
        )


async def test_login_sets_httponly_samesite_cookie(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    reply = await client.post(
        "/api/auth/login", json={"username": teacher.user.username, "password": teacher.password}
    )
    assert reply.status_code == 200
    cookie = reply.headers["set-cookie"]
    assert cookie.startswith(f"{SESSION_COOKIE}=")
    assert "HttpOnly" in cookie
    assert "SameSite=lax" in cookie or "SameSite=Lax" in cookie
    body = reply.json()
    assert body["user"]["username"] == teacher.user.username
    assert len(body["csrf_token"]) >= 20
    me = await client.get("/api/me")
    assert me.status_code == 200 and me.json()["id"] == teacher.id


async def test_state_change_without_csrf_is_refused_and_changes_nothing(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    csrf = await _login(client, teacher.user.username, teacher.password)
    student = {"username": "csrfvictim", "password": "long-enough", "role": "student"}
    refused = await client.post("/api/users", json=student)
    assert refused.status_code == 403
    assert "CSRF" in refused.json()["detail"]
    wrong = await client.post("/api/users", json=student, headers={CSRF_HEADER: "nope"})
    assert wrong.status_code == 403
    listed = await client.get("/api/users")
    assert "csrfvictim" not in {u["username"] for u in listed.json()["items"]}
    accepted = await client.post("/api/users", json=student, headers={CSRF_HEADER: csrf})
    assert accepted.status_code == 201


async def test_idle_session_expires(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    await _login(client, student.user.username, student.password)
    await _age_sessions(app, idle=dt.timedelta(minutes=31), age=dt.timedelta(minutes=31))
    reply = await client.get("/api/me")
    assert reply.status_code == 401
    assert "expired" in reply.json()["detail"]


async def test_active_session_survives_idle_limit_but_not_absolute_limit(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    await _login(client, student.user.username, student.password)
    # used 10 minutes ago, opened 11 hours ago: still good
    await _age_sessions(app, idle=dt.timedelta(minutes=10), age=dt.timedelta(hours=11))
    assert (await client.get("/api/me")).status_code == 200
    # opened 12 h 1 min ago: over the absolute limit however recently used
    await _age_sessions(app, idle=dt.timedelta(minutes=1), age=dt.timedelta(hours=12, minutes=1))
    assert (await client.get("/api/me")).status_code == 401


async def test_logout_revokes_the_session(client: httpx.AsyncClient, make_actor: MakeActor) -> None:
    student = await make_actor("student")
    csrf = await _login(client, student.user.username, student.password)
    old_cookie = client.cookies.get(SESSION_COOKIE)
    assert old_cookie
    out = await client.post("/api/auth/logout", headers={CSRF_HEADER: csrf})
    assert out.status_code == 204
    # replaying the old cookie after logout must not work
    client.cookies.set(SESSION_COOKIE, old_cookie)
    assert (await client.get("/api/me")).status_code == 401


async def test_logout_of_bearer_token_revokes_it(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    assert (await client.get("/api/me", headers=teacher.headers)).status_code == 200
    assert (await client.post("/api/auth/logout", headers=teacher.headers)).status_code == 204
    assert (await client.get("/api/me", headers=teacher.headers)).status_code == 401


async def test_role_change_revokes_sessions_and_tokens(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    admin = await make_actor("admin")
    teacher = await make_actor("teacher")
    changed = await client.patch(
        f"/api/users/{teacher.id}", json={"role": "student"}, headers=admin.headers
    )
    assert changed.status_code == 200 and changed.json()["role"] == "student"
    assert (await client.get("/api/me", headers=teacher.headers)).status_code == 401


async def test_garbage_cookie_and_token_are_401(client: httpx.AsyncClient) -> None:
    client.cookies.set(SESSION_COOKIE, "not-a-session")
    assert (await client.get("/api/me")).status_code == 401
    client.cookies.clear()
    reply = await client.get("/api/me", headers={"Authorization": "Bearer not-a-token"})
    assert reply.status_code == 401
    assert reply.headers["www-authenticate"] == "Bearer"
