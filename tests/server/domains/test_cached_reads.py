"""The mission list is served from the read cache; every change made through the API shows in
the very next read, changes made behind its back once the cache's lifetime has passed and the
entry has been read again, and concurrent misses share one query."""

from __future__ import annotations

import asyncio
from collections.abc import AsyncIterator
from typing import Any

import httpx
import pytest
from fastapi import FastAPI

from tests.server.conftest import (
    CacheClock,
    client_for,
    second_app,
    selects_run,
    write_elsewhere,
)
from tests.server.domains.conftest import World, mission_body
from tests.waiting import eventually


async def listed(client: httpx.AsyncClient, world: World, role: str) -> dict[int, dict[str, Any]]:
    reply = await client.get("/api/missions", headers=world.headers(role))
    assert reply.status_code == 200, reply.text
    return {item["id"]: item for item in reply.json()["items"]}


async def cached_listing(
    app: FastAPI, client: httpx.AsyncClient, world: World, role: str
) -> dict[int, dict[str, Any]]:
    """Lists twice and checks that the second answer came from the cache."""
    first = await listed(client, world, role)
    hits = app.state.read_cache.hits
    assert await listed(client, world, role) == first
    assert app.state.read_cache.hits == hits + 1
    return first


async def test_changes_through_the_api_show_in_the_next_read(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    teacher, ids = world.headers("teacher"), world.ids
    before = await cached_listing(app, client, world, "teacher")

    body = mission_body(ids["mini"], ids["R_idle"], [ids["A"]], title="A new one")
    created = await client.post("/api/missions", json=body, headers=teacher)
    assert created.status_code == 201, created.text
    new_id = created.json()["id"]
    after_create = await cached_listing(app, client, world, "teacher")
    assert set(after_create) == set(before) | {new_id}

    path = f"/api/missions/{new_id}"
    assert (await client.patch(path, json={"title": "Renamed"}, headers=teacher)).is_success
    assert (await cached_listing(app, client, world, "teacher"))[new_id]["title"] == "Renamed"

    assert (await client.delete(path, headers=teacher)).status_code == 204
    assert set(await listed(client, world, "teacher")) == set(before)


async def test_class_links_and_memberships_move_missions_at_once(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    ids, teacher = world.ids, world.headers("teacher")
    assert ids["M_idle"] in await cached_listing(app, client, world, "student")
    assert ids["M_idle"] not in await cached_listing(app, client, world, "student2")

    moved = await client.patch(
        f"/api/missions/{ids['M_idle']}", json={"class_ids": [ids["B"]]}, headers=teacher
    )
    assert moved.status_code == 200, moved.text
    assert ids["M_idle"] not in await listed(client, world, "student")
    student2_sees = await listed(client, world, "student2")
    assert student2_sees[ids["M_idle"]]["class_ids"] == [ids["B"]]

    # leaving class A takes M (A's) out of the student's list
    assert ids["M"] in await cached_listing(app, client, world, "student")
    left = await client.delete(f"/api/classes/{ids['A']}/members/{ids['student']}", headers=teacher)
    assert left.status_code == 204, left.text
    assert ids["M"] not in await listed(client, world, "student")


async def test_rows_the_database_changes_by_itself_count_as_changed(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    """Deleting a user nulls `created_by_id` of their missions through the foreign key
    (ON DELETE SET NULL), with no statement on `missions` at all."""
    ids = world.ids
    assert (await cached_listing(app, client, world, "teacher"))[ids["MO"]]["created_by_id"] == ids[
        "owner"
    ]
    gone = await client.delete(f"/api/users/{ids['owner']}", headers=world.headers("teacher"))
    assert gone.status_code == 204, gone.text
    assert (await listed(client, world, "teacher"))[ids["MO"]]["created_by_id"] is None


@pytest.fixture
async def short_lived_app(app: FastAPI) -> AsyncIterator[FastAPI]:
    """A second app on the same database file, whose read cache keeps answers 0.3 s."""
    async with second_app(app, read_cache_s=0.3) as other:
        yield other


async def test_a_change_made_elsewhere_shows_within_the_cache_lifetime(
    short_lived_app: FastAPI, world: World, cache_clock: CacheClock
) -> None:
    async with client_for(short_lived_app) as client:
        mission = world.ids["M2"]
        assert (await cached_listing(short_lived_app, client, world, "teacher"))[mission][
            "title"
        ] == "Drive to the red ball"
        # another process (another server, a script) writes the database directly
        write_elsewhere(
            short_lived_app, "UPDATE missions SET title = 'Changed elsewhere' WHERE id = ?", mission
        )
        assert (await listed(client, world, "teacher"))[mission]["title"] != "Changed elsewhere"
        # past its lifetime the entry is answered with once more, and read again behind
        cache_clock.advance(0.35)
        assert (await listed(client, world, "teacher"))[mission]["title"] != "Changed elsewhere"

        async def fresh() -> bool:
            return (await listed(client, world, "teacher"))[mission]["title"] == "Changed elsewhere"

        await eventually(fresh, what="the read behind the request brings the change")


async def test_concurrent_misses_share_one_query(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    with selects_run(app, "missions") as queries:
        replies = await asyncio.gather(
            *(client.get("/api/missions", headers=world.headers("teacher")) for _ in range(20))
        )
    assert {reply.status_code for reply in replies} == {200}
    assert len({reply.content for reply in replies}) == 1
    assert len(queries) == 1, queries


async def test_each_caller_gets_their_own_answer(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    """The cache key names who asks: one list never leaks into another's."""
    ids = world.ids
    for _ in range(2):
        assert set(await listed(client, world, "student")) == {ids["M"], ids["M_idle"]}
        assert set(await listed(client, world, "student2")) == {ids["M2"]}
        assert set(await listed(client, world, "student3")) == {ids["M_2"]}
        assert set(await listed(client, world, "observer")) == {ids["M"]}
    paged = await client.get("/api/missions?limit=1", headers=world.headers("teacher"))
    assert len(paged.json()["items"]) == 1


async def test_an_entry_past_twice_its_lifetime_is_never_answered_with(
    short_lived_app: FastAPI, world: World, cache_clock: CacheClock
) -> None:
    async with client_for(short_lived_app) as client:
        mission = world.ids["M2"]
        await cached_listing(short_lived_app, client, world, "teacher")
        write_elsewhere(
            short_lived_app, "UPDATE missions SET title = 'Much later' WHERE id = ?", mission
        )
        cache_clock.advance(0.65)
        assert (await listed(client, world, "teacher"))[mission]["title"] == "Much later"
