"""Classes and membership: scope by school, unique names, members of the same school."""

from __future__ import annotations

import httpx
import pytest
from fastapi import FastAPI

from tests.server.domains.conftest import World, fingerprint


async def test_teacher_creates_a_class_in_their_school(
    client: httpx.AsyncClient, world: World
) -> None:
    reply = await client.post(
        "/api/classes", json={"name": "  Rover club  "}, headers=world.headers("teacher2")
    )
    assert reply.status_code == 201, reply.text
    assert reply.json()["school_id"] == 2
    assert reply.json()["name"] == "Rover club"
    assert reply.json()["created_by_id"] == world.ids["teacher2"]


async def test_class_names_are_unique_per_school(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    before = await fingerprint(app)
    duplicate = await client.post(
        "/api/classes", json={"name": "Class A"}, headers=world.headers("teacher")
    )
    assert duplicate.status_code == 409
    assert await fingerprint(app) == before
    elsewhere = await client.post(
        "/api/classes", json={"name": "Class A"}, headers=world.headers("teacher2")
    )
    assert elsewhere.status_code == 201


@pytest.mark.parametrize(
    ("body", "field"),
    [
        ({"name": ""}, "name"),
        ({"name": "   "}, "name"),
        ({"name": "x" * 201}, "name"),
        ({"name": 7}, "name"),
        ({}, "name"),
        ({"name": "ok", "school_id": 2}, "school_id"),
    ],
)
async def test_bad_class_bodies_name_the_field(
    app: FastAPI, client: httpx.AsyncClient, world: World, body: dict, field: str
) -> None:
    before = await fingerprint(app)
    reply = await client.post("/api/classes", json=body, headers=world.headers("teacher"))
    assert reply.status_code == 422
    assert any(err["loc"][-1] == field for err in reply.json()["detail"]), reply.text
    assert await fingerprint(app) == before


async def test_members_are_added_once_and_listed(client: httpx.AsyncClient, world: World) -> None:
    path = f"/api/classes/{world.ids['A']}/members"
    added = await client.post(
        path, json={"user_id": world.ids["owner"]}, headers=world.headers("teacher")
    )
    assert added.status_code == 201, added.text
    assert added.json()["user_id"] == world.ids["owner"]
    again = await client.post(
        path, json={"user_id": world.ids["owner"]}, headers=world.headers("teacher")
    )
    assert again.status_code == 409
    members = await client.get(path, headers=world.headers("student"))
    assert {m["user_id"] for m in members.json()["items"]} == {
        world.ids["student"],
        world.ids["owner"],
    }
    owner_classes = await client.get("/api/classes", headers=world.headers("owner"))
    assert [c["id"] for c in owner_classes.json()["items"]] == [world.ids["A"]]


async def test_each_page_of_members_has_the_class_length_and_only_its_viewers(
    client: httpx.AsyncClient, world: World
) -> None:
    """A page of members, full, partial, empty or past the end, gives how many the class
    has; and the page answers only who may see the class, rows or none (404 otherwise)."""
    teacher = world.headers("teacher")
    path = f"/api/classes/{world.ids['A']}/members"
    added = await client.post(path, json={"user_id": world.ids["owner"]}, headers=teacher)
    assert added.status_code == 201, added.text
    members = [world.ids["student"], world.ids["owner"]]
    for offset, limit in ((0, 50), (0, 1), (1, 1), (1, 5), (2, 5), (9, 5)):
        params = {"offset": offset, "limit": limit}
        for role in ("admin", "teacher", "student", "owner"):
            page = await client.get(path, params=params, headers=world.headers(role))
            assert page.status_code == 200, (role, params, page.text)
            assert page.json()["total"] == 2, (role, params)
            listed = [member["user_id"] for member in page.json()["items"]]
            assert listed == sorted(members)[offset : offset + limit], (role, params)
        for role in ("student2", "teacher2", "observer", "student3"):
            page = await client.get(path, params=params, headers=world.headers(role))
            assert page.status_code == 404, (role, params, page.text)
    created = await client.post("/api/classes", json={"name": "Nobody yet"}, headers=teacher)
    empty = f"/api/classes/{created.json()['id']}/members"
    for role, status in (("admin", 200), ("teacher", 200), ("student", 404), ("teacher2", 404)):
        page = await client.get(empty, headers=world.headers(role))
        assert page.status_code == status, (role, page.text)
        if status == 200:
            assert page.json() == {"items": [], "total": 0, "offset": 0, "limit": 50}
    unknown = await client.get("/api/classes/99999/members", headers=world.headers("admin"))
    assert unknown.status_code == 404


async def test_a_member_must_be_of_the_class_school(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    before = await fingerprint(app)
    path = f"/api/classes/{world.ids['A']}/members"
    # the admin sees the observer of school 2, so the answer names the field
    foreign = await client.post(
        path, json={"user_id": world.ids["observer"]}, headers=world.headers("admin")
    )
    assert foreign.status_code == 422
    assert foreign.json()["detail"][0]["loc"] == ["body", "user_id"]
    # a teacher does not see users of another school at all
    hidden = await client.post(
        path, json={"user_id": world.ids["teacher2"]}, headers=world.headers("teacher")
    )
    assert hidden.status_code == 404
    unknown = await client.post(path, json={"user_id": 99999}, headers=world.headers("teacher"))
    assert unknown.status_code == 404
    for bad in ("abc", 0, -3, 2**40, None):
        reply = await client.post(path, json={"user_id": bad}, headers=world.headers("teacher"))
        assert reply.status_code == 422, (bad, reply.text)
    assert await fingerprint(app) == before


async def test_removing_a_member_ends_their_view(client: httpx.AsyncClient, world: World) -> None:
    gone = await client.delete(
        f"/api/classes/{world.ids['A']}/members/{world.ids['student']}",
        headers=world.headers("teacher"),
    )
    assert gone.status_code == 204
    assert (
        await client.get(f"/api/classes/{world.ids['A']}", headers=world.headers("student"))
    ).status_code == 404
    missions = await client.get("/api/missions", headers=world.headers("student"))
    assert missions.json()["items"] == []
    # the student's own run stays theirs
    run = await client.get(f"/api/runs/{world.ids['X']}", headers=world.headers("student"))
    assert run.status_code == 200
    again = await client.delete(
        f"/api/classes/{world.ids['A']}/members/{world.ids['student']}",
        headers=world.headers("teacher"),
    )
    assert again.status_code == 404


@pytest.mark.parametrize("class_id", ["99999", "0", "-1", "abc", str(2**63)])
async def test_unknown_or_malformed_class_ids(
    client: httpx.AsyncClient, world: World, class_id: str
) -> None:
    reply = await client.get(f"/api/classes/{class_id}", headers=world.headers("admin"))
    assert reply.status_code == (404 if class_id == "99999" else 422)
    assert "detail" in reply.json()
