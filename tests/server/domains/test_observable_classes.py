"""The classes a teacher may make observers of a mission: every school's, named with it."""

from __future__ import annotations

import httpx

from tests.server.domains.conftest import World


async def test_a_teacher_finds_other_schools_classes_by_name(
    client: httpx.AsyncClient, world: World
) -> None:
    headers = world.headers("teacher")
    found = await client.get("/api/classes/observable?q=class o", headers=headers)
    assert found.status_code == 200, found.text
    assert [(c["name"], c["school_name"]) for c in found.json()["items"]] == [
        ("Class O", "Other School")
    ]
    # by its school's name too, in order of school and name
    by_school = await client.get("/api/classes/observable?q=other", headers=headers)
    assert [c["name"] for c in by_school.json()["items"]] == ["Class C2", "Class O"]
    # named by id (the edit form's chosen ones); a wildcard is taken as a letter
    named = await client.get(f"/api/classes/observable?id={world.ids['O']}", headers=headers)
    assert [c["id"] for c in named.json()["items"]] == [world.ids["O"]]
    wild = await client.get("/api/classes/observable?q=%25", headers=headers)
    assert wild.json()["total"] == 0


async def test_students_and_observers_may_not_list_every_school_s_classes(
    client: httpx.AsyncClient, world: World
) -> None:
    for role in ("student", "observer"):
        answer = await client.get("/api/classes/observable", headers=world.headers(role))
        assert answer.status_code == 403, (role, answer.text)
