"""Change events: a commit that changed watched rows is one frame per table on the bus,
`changes:{table}`, naming the rows; a rollback is none."""

from __future__ import annotations

import asyncio

import httpx
import pytest
from fastapi import FastAPI
from sqlalchemy import update

from server.accounts.models import User
from server.core.change_events import Change, ChangeWaiter, channel_of
from server.runtime import runtime_of
from tests.server.conftest import MakeActor


def collect(app: FastAPI, table: str) -> list[Change]:
    seen: list[Change] = []
    runtime_of(app).bus.subscribe(
        channel_of(table), lambda frame, _thin: seen.append(Change.parse(frame))
    )
    return seen


async def test_a_committed_change_names_its_rows(
    app: FastAPI, client: httpx.AsyncClient, make_actor: MakeActor
) -> None:
    admin = await make_actor("admin")
    users = collect(app, "users")
    made = await client.post(
        "/api/users",
        json={"username": "newcomer", "password": "pw-newcomer-secret", "role": "student"},
        headers=admin.headers,
    )
    assert made.status_code == 201, made.text
    new_id = made.json()["id"]
    assert Change("users", frozenset({new_id})) in users

    users.clear()
    gone = await client.patch(
        f"/api/users/{new_id}", json={"is_active": False}, headers=admin.headers
    )
    assert gone.status_code == 200, gone.text
    assert Change("users", frozenset({new_id})) in users


async def test_a_rollback_publishes_nothing(app: FastAPI, make_actor: MakeActor) -> None:
    student = await make_actor("student")
    users = collect(app, "users")
    with pytest.raises(RuntimeError):
        async with runtime_of(app).db.transaction() as session:
            row = await session.get(User, student.id)
            assert row is not None
            row.display_name = "never stored"
            await session.flush()
            raise RuntimeError("the unit of work fails after its flush")
    assert users == []


async def test_a_statement_names_unknown_rows(app: FastAPI, make_actor: MakeActor) -> None:
    await make_actor("student")
    users = collect(app, "users")
    async with runtime_of(app).db.transaction() as session:
        await session.execute(update(User).values(display_name="everyone"))
    assert users == [Change("users", None)]


async def test_a_waiter_gathers_changes_until_taken(app: FastAPI) -> None:
    bus = runtime_of(app).bus
    waiter = ChangeWaiter(bus, ["runs", "rovers"])
    try:
        assert await waiter.wait(0.01) is False
        bus.publish("changes:runs", Change("runs", frozenset({1})).frame())
        bus.publish("changes:runs", Change("runs", frozenset({2})).frame())
        bus.publish("changes:rovers", Change("rovers", None).frame())
        bus.publish("changes:runs", "not a change")  # ignored, with a warning
        assert await waiter.wait(5.0) is True
        assert waiter.take() == {"runs": {1, 2}, "rovers": None}
        assert await waiter.wait(0.01) is False
        # a commit in a worker thread is noted on the waiter's loop
        await asyncio.to_thread(
            bus.publish, "changes:rovers", Change("rovers", frozenset({7})).frame()
        )
        assert await waiter.wait(5.0) is True
        assert waiter.take() == {"rovers": {7}}
    finally:
        waiter.close()


def test_a_malformed_frame_is_named() -> None:
    with pytest.raises(ValueError, match="names no table"):
        Change.parse('{"ids": [1]}')
    with pytest.raises(ValueError, match="not a list of integers"):
        Change.parse('{"table": "runs", "ids": ["1"]}')
    with pytest.raises(ValueError, match="not JSON"):
        Change.parse("{")


async def test_followers_of_a_row_are_told_of_its_changes_only(app: FastAPI) -> None:
    runtime = runtime_of(app)
    bus, followers = runtime.bus, runtime.row_followers
    told: list[str] = []
    stop_three = followers.follow("rovers", 3, lambda: told.append("three"))
    followers.follow("rovers", 4, lambda: told.append("four"))
    bus.publish("changes:rovers", Change("rovers", frozenset({3, 5})).frame())
    assert told == ["three"]
    told.clear()
    bus.publish("changes:rovers", Change("rovers", None).frame())  # unknown rows: all told
    assert sorted(told) == ["four", "three"]
    told.clear()
    stop_three()
    bus.publish("changes:rovers", Change("rovers", frozenset({3})).frame())
    assert told == []
    assert followers.followers("rovers") == 1
