"""Yards: the shipped ones seeded on start, admins add validated documents."""

from __future__ import annotations

import httpx
import pytest
from fastapi import FastAPI
from sqlalchemy import func, select

from localization.yard import load_yard, shipped_yard_names
from server.runtime import runtime_of
from server.yards.models import Yard
from server.yards.service import sync_shipped_yards
from tests.server.domains.conftest import World, fingerprint


async def test_shipped_yards_with_their_maps(client: httpx.AsyncClient, world: World) -> None:
    reply = await client.get("/api/yards", headers=world.headers("student"))
    by_name = {y["name"]: y for y in reply.json()["items"]}
    for name in shipped_yard_names():
        yard = by_name[name]
        document = load_yard(name).to_dict()
        assert yard["map"] == document
        assert yard["kind"] == document["kind"] in ("physical", "virtual")
        assert yard["title"] == document["title"]
        assert yard["school_id"] is None
        one = await client.get(f"/api/yards/{yard['id']}", headers=world.headers("observer"))
        assert one.json() == yard


async def test_the_sync_is_idempotent_and_refreshes_changed_maps(
    app: FastAPI, world: World
) -> None:
    async with runtime_of(app).db.transaction() as session:
        mini = await session.scalar(select(Yard).where(Yard.name == "mini"))
        assert mini is not None
        mini.document = {"stale": True}
    await sync_shipped_yards(runtime_of(app).db)
    await sync_shipped_yards(runtime_of(app).db)
    async with runtime_of(app).db.transaction() as session:
        count = await session.scalar(select(func.count(Yard.id)).where(Yard.school_id.is_(None)))
        mini = await session.scalar(select(Yard).where(Yard.name == "mini"))
    assert count == len(shipped_yard_names())
    assert mini is not None and mini.document == load_yard("mini").to_dict()


async def test_admin_adds_a_yard(client: httpx.AsyncClient, world: World) -> None:
    document = load_yard("main").to_dict() | {"name": "gym", "kind": "physical", "title": "Gym"}
    reply = await client.post("/api/yards", json=document, headers=world.headers("admin"))
    assert reply.status_code == 201, reply.text
    assert reply.json()["map"] == document
    assert reply.json()["school_id"] is None
    duplicate = await client.post("/api/yards", json=document, headers=world.headers("admin"))
    assert duplicate.status_code == 409


@pytest.mark.parametrize(
    ("change", "words"),
    [
        ({"size": [0, 5]}, "size"),
        ({"kind": "lunar"}, "kind"),
        ({"landmarks": "none"}, "landmarks"),
        ({"start": {"x": 1}}, "start.y"),
        ({"name": ""}, "name"),
    ],
)
async def test_a_bad_yard_document_is_a_422_naming_the_field(
    app: FastAPI, client: httpx.AsyncClient, world: World, change: dict, words: str
) -> None:
    before = await fingerprint(app)
    document = load_yard("mini").to_dict() | {"name": "broken"} | change
    reply = await client.post("/api/yards", json=document, headers=world.headers("admin"))
    assert reply.status_code == 422
    assert words in reply.json()["detail"][0]["msg"], reply.text
    assert await fingerprint(app) == before


@pytest.mark.parametrize("body", [[1, 2], "yard", 3, None])
async def test_a_yard_must_be_a_json_object(
    client: httpx.AsyncClient, world: World, body: object
) -> None:
    reply = await client.post("/api/yards", json=body, headers=world.headers("admin"))
    assert reply.status_code == 422


async def test_a_school_yard_needs_a_school(client: httpx.AsyncClient, world: World) -> None:
    document = load_yard("mini").to_dict() | {"name": "orphan"}
    missing = await client.post(
        "/api/yards?school_id=999", json=document, headers=world.headers("admin")
    )
    assert missing.status_code == 404
    own = await client.post("/api/yards?school_id=2", json=document, headers=world.headers("admin"))
    assert own.status_code == 201
    seen = await client.get("/api/yards", headers=world.headers("teacher"))
    assert "orphan" not in {y["name"] for y in seen.json()["items"]}


async def test_a_school_sees_the_shared_yards_and_its_own_in_order_of_id_page_by_page(
    client: httpx.AsyncClient, world: World
) -> None:
    """The list of a school's view merges the shared yards and its own by id (two index
    reads, `repository._SCHOOL_YARDS`): shared, own and another school's added in turn."""
    school_id = (await client.get("/api/me", headers=world.headers("student"))).json()["school_id"]
    other_school = 2 if school_id != 2 else 1
    for name, school in [
        ("own-a", school_id),
        ("shared-b", None),
        ("other-c", other_school),
        ("own-d", school_id),
        ("shared-e", None),
    ]:
        document = load_yard("mini").to_dict() | {"name": name}
        query = "" if school is None else f"?school_id={school}"
        added = await client.post(
            f"/api/yards{query}", json=document, headers=world.headers("admin")
        )
        assert added.status_code == 201, added.text
    everything = await client.get("/api/yards?limit=500", headers=world.headers("admin"))
    expected = [
        yard for yard in everything.json()["items"] if yard["school_id"] in (None, school_id)
    ]
    assert [y["id"] for y in expected] == sorted(y["id"] for y in expected)
    assert {"own-a", "shared-b", "own-d", "shared-e"} <= {y["name"] for y in expected}
    seen = await client.get("/api/yards?limit=500", headers=world.headers("student"))
    assert seen.json() == {"items": expected, "total": len(expected), "offset": 0, "limit": 500}
    pages = []
    for offset in range(0, len(expected) + 2, 2):  # full pages: counted, the last one past
        page = await client.get(
            f"/api/yards?offset={offset}&limit=2", headers=world.headers("student")
        )
        assert page.json()["total"] == len(expected)
        pages += page.json()["items"]
    assert pages == expected
