"""The mission list is read afresh by every request (no answer is cached): every change shows
in the very next read, whether made through the API, by the database itself (a foreign key)
or behind the server's back (another process)."""

from __future__ import annotations

from typing import Any

import httpx
from fastapi import FastAPI

from tests.server.conftest import (
    write_elsewhere,
)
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
