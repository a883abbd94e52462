"""The mission list: each mission's JSON is kept in the database's read cache, and every
change shows in the very next read, whether made through the API, by the database itself (a
foreign key) or behind the server's back (another process): the database's own triggers tick
the counter the cache rests on."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import httpx
import pytest
from fastapi import FastAPI
from sqlalchemy import insert, update

from server.core.change_counters import MISSIONS
from server.core.database import Database
from server.missions.models import Mission, MissionClass
from server.rovers.models import Rover
from server.runtime import runtime_of
from tests.server.conftest import statements_run, write_elsewhere
from tests.server.domains.conftest import World, mission_body


async def listed(client: httpx.AsyncClient, world: World, role: str) -> dict[int, dict[str, Any]]:
    reply = await client.get("/api/missions", headers=world.headers(role))
    assert reply.status_code == 200, reply.text
    return {item["id"]: item for item in reply.json()["items"]}


async def listed_twice(
    app: FastAPI, client: httpx.AsyncClient, world: World, role: str
) -> dict[int, dict[str, Any]]:
    """Lists twice: a read changes nothing, so the two answers are the same."""
    first = await listed(client, world, role)
    assert await listed(client, world, role) == first
    return first


async def test_changes_through_the_api_show_in_the_next_read(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    teacher, ids = world.headers("teacher"), world.ids
    before = await listed_twice(app, client, world, "teacher")

    body = mission_body(ids["mini"], ids["R_idle"], [ids["A"]], title="A new one")
    created = await client.post("/api/missions", json=body, headers=teacher)
    assert created.status_code == 201, created.text
    new_id = created.json()["id"]
    after_create = await listed_twice(app, client, world, "teacher")
    assert set(after_create) == set(before) | {new_id}

    path = f"/api/missions/{new_id}"
    assert (await client.patch(path, json={"title": "Renamed"}, headers=teacher)).is_success
    assert (await listed_twice(app, client, world, "teacher"))[new_id]["title"] == "Renamed"

    assert (await client.delete(path, headers=teacher)).status_code == 204
    assert set(await listed(client, world, "teacher")) == set(before)


async def test_class_links_and_memberships_move_missions_at_once(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    ids, teacher = world.ids, world.headers("teacher")
    assert ids["M_idle"] in await listed_twice(app, client, world, "student")
    assert ids["M_idle"] not in await listed_twice(app, client, world, "student2")

    moved = await client.patch(
        f"/api/missions/{ids['M_idle']}", json={"class_ids": [ids["B"]]}, headers=teacher
    )
    assert moved.status_code == 200, moved.text
    assert ids["M_idle"] not in await listed(client, world, "student")
    student2_sees = await listed(client, world, "student2")
    assert student2_sees[ids["M_idle"]]["class_ids"] == [ids["B"]]

    # leaving class A takes M (A's) out of the student's list
    assert ids["M"] in await listed_twice(app, client, world, "student")
    left = await client.delete(f"/api/classes/{ids['A']}/members/{ids['student']}", headers=teacher)
    assert left.status_code == 204, left.text
    assert ids["M"] not in await listed(client, world, "student")


async def test_rows_the_database_changes_by_itself_count_as_changed(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    """Deleting a user nulls `created_by_id` of their missions through the foreign key
    (ON DELETE SET NULL), with no statement on `missions` at all."""
    ids = world.ids
    assert (await listed_twice(app, client, world, "teacher"))[ids["MO"]]["created_by_id"] == ids[
        "owner"
    ]
    gone = await client.delete(f"/api/users/{ids['owner']}", headers=world.headers("teacher"))
    assert gone.status_code == 204, gone.text
    assert (await listed(client, world, "teacher"))[ids["MO"]]["created_by_id"] is None


async def test_a_change_made_elsewhere_shows_in_the_next_read(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    mission = world.ids["M2"]
    listing = await listed_twice(app, client, world, "teacher")
    assert listing[mission]["title"] == "Drive to the red ball"
    # another process (another server, a script) writes the database directly
    write_elsewhere(app, "UPDATE missions SET title = 'Changed elsewhere' WHERE id = ?", mission)
    assert (await listed(client, world, "teacher"))[mission]["title"] == "Changed elsewhere"


async def test_each_caller_gets_their_own_answer(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    """One list never leaks into another's."""
    ids = world.ids
    for _ in range(2):
        assert set(await listed(client, world, "student")) == {ids["M"], ids["M_idle"]}
        assert set(await listed(client, world, "student2")) == {ids["M2"]}
        assert set(await listed(client, world, "student3")) == {ids["M_2"]}
        assert set(await listed(client, world, "observer")) == {ids["M"]}
    paged = await client.get("/api/missions?limit=1", headers=world.headers("teacher"))
    assert len(paged.json()["items"]) == 1


def _reads_mission_rows(seen: list[str]) -> bool:
    return any("missions.title" in sql for sql in seen)


async def test_a_kept_page_is_the_page_read_afresh_byte_for_byte(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    """Read with nothing kept, a page reads the missions' rows; read again, it reads who sees
    which (their ids) and answers the JSON kept: the same bytes, for every role and page."""
    cache = runtime_of(app).db.cache
    for role in ("admin", "teacher", "student", "owner", "observer", "teacher2"):
        for query in ("", "?limit=2", "?offset=1&limit=2", "?offset=50"):
            path = f"/api/missions{query}"
            cache.clear()
            with statements_run(app) as fresh_seen:
                fresh = await client.get(path, headers=world.headers(role))
            with statements_run(app) as kept_seen:
                kept = await client.get(path, headers=world.headers(role))
            assert fresh.status_code == kept.status_code == 200, (role, query, fresh.text)
            assert kept.content == fresh.content, (role, query)
            if fresh.json()["items"]:
                assert _reads_mission_rows(fresh_seen), (role, query, fresh_seen)
            assert not _reads_mission_rows(kept_seen), (role, query, kept_seen)
    everything = await client.get("/api/missions", headers=world.headers("admin"))
    assert cache.size_of(MISSIONS) == len(everything.json()["items"]) == 5


async def test_a_rover_renamed_or_a_class_linked_elsewhere_shows_in_the_next_read(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    """What a listed mission shows of other rows (its rover's name, its class links) is
    as current as the mission itself."""
    ids = world.ids
    before = await listed_twice(app, client, world, "student2")
    assert before[ids["M2"]]["rover_name"] == "R2"
    write_elsewhere(app, "UPDATE rovers SET name = 'Renamed rover' WHERE id = ?", ids["R2"])
    assert (await listed(client, world, "student2"))[ids["M2"]]["rover_name"] == "Renamed rover"
    assert ids["M_idle"] not in await listed_twice(app, client, world, "student2")
    write_elsewhere(
        app,
        "INSERT INTO mission_classes (mission_id, class_id, observer) VALUES (?, ?, 0)",
        ids["M_idle"],
        ids["B"],
    )
    linked = await listed(client, world, "student2")
    assert linked[ids["M_idle"]]["class_ids"] == sorted([ids["A"], ids["B"]])
    assert (await listed(client, world, "student"))[ids["M_idle"]]["class_ids"] == sorted(
        [ids["A"], ids["B"]]
    )


@pytest.mark.backends  # (the triggers of both dialects)
async def test_writes_by_another_database_show_in_the_next_read(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    """Another server's `Database` on the same database (its change collector is its own):
    a mission retitled, a rover renamed, a class linked, each seen by the next list."""
    ids = world.ids
    kept = await listed_twice(app, client, world, "student2")
    assert kept[ids["M2"]]["title"] != "Elsewhere" and ids["M_idle"] not in kept
    other = Database(runtime_of(app).settings.resolved_database_url)
    try:
        writes: list[tuple[Any, Callable[[dict[int, dict[str, Any]]], bool]]] = [
            (
                update(Mission).where(Mission.id == ids["M2"]).values(title="Elsewhere"),
                lambda seen: seen[ids["M2"]]["title"] == "Elsewhere",
            ),
            (
                update(Rover).where(Rover.id == ids["R2"]).values(name="Moved"),
                lambda seen: seen[ids["M2"]]["rover_name"] == "Moved",
            ),
            (
                insert(MissionClass).values(mission_id=ids["M_idle"], class_id=ids["B"]),
                lambda seen: ids["B"] in seen[ids["M_idle"]]["class_ids"],
            ),
        ]
        for write, shows in writes:
            async with other.transaction() as session:
                await session.execute(write)
            assert shows(await listed_twice(app, client, world, "student2")), write
    finally:
        await other.dispose()
