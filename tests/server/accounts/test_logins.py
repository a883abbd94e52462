"""Logins: wrong passwords, per-account throttling with Retry-After, a class behind one NAT."""

from __future__ import annotations

import datetime as dt

import httpx
import pytest
from fastapi import FastAPI
from sqlalchemy import func, select, update

from server.accounts.models import LoginFailure
from server.runtime import runtime_of
from tests.server.conftest import MakeActor

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends


async def _token(client: httpx.AsyncClient, username: str, password: str) -> httpx.Response:
    return await client.post("/api/auth/token", data={"username": username, "password": password})


async def test_wrong_password_and_unknown_user_look_the_same(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    wrong = await _token(client, student.user.username, "wrong-password")
    unknown = await _token(client, "nobody-here", "wrong-password")
    assert wrong.status_code == unknown.status_code == 401
    assert wrong.json() == unknown.json() == {"detail": "Incorrect username or password"}


async def test_missing_form_field_is_422_naming_it(client: httpx.AsyncClient) -> None:
    reply = await client.post("/api/auth/token", data={"username": "someone"})
    assert reply.status_code == 422
    assert ["body", "password"] in [err["loc"] for err in reply.json()["detail"]]


async def test_throttle_after_five_failures_with_growing_backoff(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    student = await make_actor("student")
    name = student.user.username
    for _ in range(5):
        assert (await _token(client, name, "wrong-password")).status_code == 401
    throttled = await _token(client, name, student.password)
    assert throttled.status_code == 429
    first_wait = int(throttled.headers["Retry-After"])
    assert first_wait >= 1
    # the throttled attempt itself is not counted as a failure
    async with runtime_of(app).db.transaction() as session:
        count = await session.scalar(
            select(func.count()).select_from(LoginFailure).where(LoginFailure.username == name)
        )
    assert count == 5
    # once the back-off has passed, one more failure makes the next wait longer
    async with runtime_of(app).db.transaction() as session:
        await session.execute(
            update(LoginFailure).values(at=dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5))
        )
    assert (await _token(client, name, "wrong-password")).status_code == 401
    again = await _token(client, name, student.password)
    assert again.status_code == 429
    assert int(again.headers["Retry-After"]) > first_wait
    # after the wait a correct password works and clears the record
    async with runtime_of(app).db.transaction() as session:
        await session.execute(
            update(LoginFailure).values(at=dt.datetime.now(dt.UTC) - dt.timedelta(minutes=5))
        )
    assert (await _token(client, name, student.password)).status_code == 200
    assert (await _token(client, name, "wrong-password")).status_code == 401


async def test_hourly_cap(app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor) -> None:
    student = await make_actor("student")
    old = dt.datetime.now(dt.UTC) - dt.timedelta(minutes=30)
    async with runtime_of(app).db.transaction() as session:
        session.add_all(
            LoginFailure(username=student.user.username, remote_addr="127.0.0.1", at=old)
            for _ in range(100)
        )
    reply = await _token(client, student.user.username, student.password)
    assert reply.status_code == 429
    # the cap lifts an hour after the latest failure: about 30 minutes from now
    assert 1700 <= int(reply.headers["Retry-After"]) <= 1801


async def test_one_account_throttled_does_not_block_the_class(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    """A whole class logs in from one school address while one student is locked out."""
    students = [await make_actor("student") for _ in range(6)]
    locked = students[0]
    for _ in range(6):
        await _token(client, locked.user.username, "wrong-password")
    assert (await _token(client, locked.user.username, locked.password)).status_code == 429
    for other in students[1:]:
        reply = await _token(client, other.user.username, other.password)
        assert reply.status_code == 200, reply.text


async def test_inactive_user_cannot_log_in(
    client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    teacher = await make_actor("teacher")
    student = await make_actor("student")
    off = await client.patch(
        f"/api/users/{student.id}", json={"is_active": False}, headers=teacher.headers
    )
    assert off.status_code == 200
    assert (await _token(client, student.user.username, student.password)).status_code == 401
    assert (await client.get("/api/me", headers=student.headers)).status_code == 401
