"""Missions: the shape, delays and windows, references checked, scope, PATCH semantics."""

from __future__ import annotations

from typing import Any

import httpx
import pytest
from fastapi import FastAPI

from tests.server.domains.conftest import World, fingerprint, mission_body

FULL_FIELDS = {
    "id",
    "rover_name",
    "objectives",
    "template",
    "school_id",
    "created_by_id",
    "title",
    "description",
    "kind",
    "yard_id",
    "rover_id",
    "uplink_delay_s",
    "downlink_delay_s",
    "windows",
    "class_ids",
    "observer_class_ids",
    "uplink_bandwidth_bps",
    "downlink_bandwidth_bps",
    "message_ttl_s",
    "params",
    "created_at",
    "updated_at",
}


def body_for(world: World, **extra: Any) -> dict[str, Any]:
    return mission_body(world.ids["mini"], world.ids["R_idle"], [world.ids["A"]], **extra)


async def test_a_mission_keeps_everything_it_was_given(
    client: httpx.AsyncClient, world: World
) -> None:
    windows = {
        "up": {"intervals": [[0, 600], [1200, 1800]]},
        "down": {"period_s": 3600, "open_s": 900, "offset_s": 60},
    }
    body = body_for(
        world,
        description="Find the blue tag",
        kind="script",
        uplink_delay_s=1200,
        downlink_delay_s=86400,
        windows=windows,
        observer_class_ids=[world.ids["O"]],
        uplink_bandwidth_bps=9600,
        downlink_bandwidth_bps=250000,
        message_ttl_s=7200,
        params={"note": "conjunction"},
        objectives=[{"kind": "no_collision", "title": "Touch nothing"}],
    )
    reply = await client.post("/api/missions", json=body, headers=world.headers("teacher"))
    assert reply.status_code == 201, reply.text
    mission = reply.json()
    assert set(mission) == FULL_FIELDS
    assert mission["rover_name"] == "R_idle"  # one name for everyone, students too
    for key, value in body.items():
        assert mission[key] == value, key
    assert mission["school_id"] == 1 and mission["created_by_id"] == world.ids["teacher"]
    again = await client.get(f"/api/missions/{mission['id']}", headers=world.headers("observer"))
    assert again.json() == mission


async def test_a_teamsim_mission_needs_no_rover(client: httpx.AsyncClient, world: World) -> None:
    body = mission_body(world.ids["main"], None, [], params={"case": 3, "seed": 7})
    reply = await client.post("/api/missions", json=body, headers=world.headers("teacher"))
    assert reply.status_code == 201, reply.text
    assert reply.json()["rover_id"] is None and reply.json()["params"] == {"case": 3, "seed": 7}


BAD_FIELDS: list[tuple[dict[str, Any], str]] = [
    ({"uplink_delay_s": -1}, "uplink_delay_s"),
    ({"downlink_delay_s": 86400.5}, "downlink_delay_s"),
    ({"uplink_delay_s": "soon"}, "uplink_delay_s"),
    ({"uplink_delay_s": None}, "uplink_delay_s"),
    ({"kind": "drive"}, "kind"),
    ({"title": ""}, "title"),
    ({"title": None}, "title"),
    ({"class_ids": "A"}, "class_ids"),
    ({"class_ids": [1, 1]}, "class_ids"),
    ({"yard_id": 0}, "yard_id"),
    ({"uplink_bandwidth_bps": 0}, "uplink_bandwidth_bps"),
    ({"message_ttl_s": -5}, "message_ttl_s"),
    ({"params": [1, 2]}, "params"),
    ({"params": {"blob": "x" * 20000}}, "params"),
    ({"colour": "red"}, "colour"),
    # windows: shape, order, overlap, spans
    ({"windows": {"up": {"intervals": [[10, 5]]}}}, "windows"),
    ({"windows": {"up": {"intervals": [[0, 10], [5, 20]]}}}, "windows"),
    ({"windows": {"up": {"intervals": [[20, 30], [0, 10]]}}}, "windows"),
    ({"windows": {"up": {"intervals": [[-1, 10]]}}}, "windows"),
    ({"windows": {"up": {"intervals": [[0, 10, 20]]}}}, "windows"),
    ({"windows": {"down": {"period_s": 60, "open_s": 61}}}, "windows"),
    ({"windows": {"down": {"period_s": 60, "open_s": 0}}}, "windows"),
    ({"windows": {"down": {"period_s": 0, "open_s": 0}}}, "windows"),
    ({"windows": {"down": {"period_s": 60}}}, "windows"),
    ({"windows": {"down": {"period_s": 60, "open_s": 10, "phase": 3}}}, "windows"),
    ({"windows": {"sideways": None}}, "windows"),
    ({"windows": [0, 10]}, "windows"),
]


@pytest.mark.parametrize(("change", "field"), BAD_FIELDS)
async def test_bad_mission_bodies_name_the_field(
    app: FastAPI, client: httpx.AsyncClient, world: World, change: dict[str, Any], field: str
) -> None:
    before = await fingerprint(app)
    reply = await client.post(
        "/api/missions", json=body_for(world) | change, headers=world.headers("teacher")
    )
    assert reply.status_code == 422, reply.text
    assert any(field in err["loc"] for err in reply.json()["detail"]), reply.text
    assert await fingerprint(app) == before


REFERENCE_ERRORS: list[tuple[str, dict[str, Any], str]] = [
    ("teacher", {"kind": "teleop", "rover_id": None}, "rover_id"),
    ("teacher", {"rover_id": 99999}, "rover_id"),
    ("teacher", {"rover_id": "R_2"}, "rover_id"),  # another school's rover
    ("teacher", {"yard_id": "main"}, "rover_id"),  # R_idle is in mini
    ("teacher", {"yard_id": 99999}, "yard_id"),
    ("teacher2", {"yard_id": "hall1", "rover_id": None, "kind": "teamsim"}, "yard_id"),
    ("teacher", {"class_ids": ["C2"]}, "class_ids"),  # another school's class
    ("teacher", {"class_ids": [99999]}, "class_ids"),
    ("teacher", {"observer_class_ids": [99999]}, "observer_class_ids"),
    ("teacher", {"observer_class_ids": ["A"]}, "observer_class_ids"),  # both lists
    ("owner", {}, "rover_id"),  # a student uses only rovers of their own
    ("owner", {"rover_id": "RO", "class_ids": ["A"]}, "class_ids"),  # not their class
]


@pytest.mark.parametrize(("role", "change", "field"), REFERENCE_ERRORS)
async def test_references_are_checked(
    app: FastAPI,
    client: httpx.AsyncClient,
    world: World,
    role: str,
    change: dict[str, Any],
    field: str,
) -> None:
    def resolve(value: Any) -> Any:
        if isinstance(value, list):
            return [resolve(v) for v in value]
        return world.ids[value] if isinstance(value, str) and value in world.ids else value

    body = body_for(world) | {key: resolve(value) for key, value in change.items()}
    before = await fingerprint(app)
    reply = await client.post("/api/missions", json=body, headers=world.headers(role))
    assert reply.status_code == 422, reply.text
    assert reply.json()["detail"][0]["loc"] == ["body", field], reply.text
    assert await fingerprint(app) == before


async def test_an_allowed_student_makes_their_own_mission(
    client: httpx.AsyncClient, world: World
) -> None:
    body = mission_body(world.ids["mini"], world.ids["RO"], [], title="My own drive")
    reply = await client.post("/api/missions", json=body, headers=world.headers("owner"))
    assert reply.status_code == 201, reply.text
    mission_id = reply.json()["id"]
    run = await client.post(f"/api/missions/{mission_id}/runs", headers=world.headers("owner"))
    assert run.status_code == 201, run.text
    # RO drives one run at a time, whichever of its missions it is on
    other = await client.post(
        f"/api/missions/{world.ids['MO']}/runs", headers=world.headers("owner")
    )
    assert other.status_code == 409
    seen = await client.get(f"/api/missions/{mission_id}", headers=world.headers("teacher"))
    assert seen.status_code == 200
    assert (
        await client.get(f"/api/missions/{mission_id}", headers=world.headers("student"))
    ).status_code == 404


async def test_patch_changes_only_what_is_sent(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    path = f"/api/missions/{world.ids['M']}"
    before = (await client.get(path, headers=world.headers("teacher"))).json()
    windows = {"up": None, "down": {"period_s": 100, "open_s": 50, "offset_s": 0}}
    reply = await client.patch(
        path, json={"downlink_delay_s": 30, "windows": windows}, headers=world.headers("teacher")
    )
    assert reply.status_code == 200, reply.text
    after = reply.json()
    assert after["downlink_delay_s"] == 30 and after["windows"] == windows
    unchanged = {k for k in FULL_FIELDS if k not in ("downlink_delay_s", "windows", "updated_at")}
    assert {k: after[k] for k in unchanged} == {k: before[k] for k in unchanged}
    cleared = await client.patch(path, json={"windows": None}, headers=world.headers("teacher"))
    assert cleared.json()["windows"] is None
    snapshot = await fingerprint(app)
    for change in ({"title": None}, {"class_ids": None}, {"uplink_delay_s": 90000}):
        refused = await client.patch(path, json=change, headers=world.headers("teacher"))
        assert refused.status_code == 422, (change, refused.text)
        assert "detail" in refused.json()
    assert await fingerprint(app) == snapshot


async def test_patching_classes_moves_who_sees_the_mission(
    client: httpx.AsyncClient, world: World
) -> None:
    path = f"/api/missions/{world.ids['M']}"
    reply = await client.patch(
        path,
        json={"class_ids": [world.ids["B"]], "observer_class_ids": []},
        headers=world.headers("teacher"),
    )
    assert reply.status_code == 200, reply.text
    assert reply.json()["class_ids"] == [world.ids["B"]]
    assert reply.json()["observer_class_ids"] == []
    assert (await client.get(path, headers=world.headers("student"))).status_code == 404
    assert (await client.get(path, headers=world.headers("observer"))).status_code == 404
    assert (await client.get(path, headers=world.headers("student2"))).status_code == 200


async def test_a_mission_with_an_active_run_is_not_deleted(
    client: httpx.AsyncClient, world: World
) -> None:
    path = f"/api/missions/{world.ids['M']}"
    assert (await client.delete(path, headers=world.headers("teacher"))).status_code == 409
    await client.post(f"/api/runs/{world.ids['X']}/end", headers=world.headers("teacher"))
    assert (await client.delete(path, headers=world.headers("teacher"))).status_code == 204
    assert (await client.get(path, headers=world.headers("teacher"))).status_code == 404
    run = await client.get(f"/api/runs/{world.ids['X']}", headers=world.headers("teacher"))
    assert run.status_code == 404  # its runs went with it


async def test_lists_are_paginated(client: httpx.AsyncClient, world: World) -> None:
    first = await client.get("/api/missions?limit=2", headers=world.headers("admin"))
    second = await client.get("/api/missions?limit=2&offset=2", headers=world.headers("admin"))
    assert first.json()["total"] == second.json()["total"] == 5
    ids = [m["id"] for m in first.json()["items"] + second.json()["items"]]
    assert len(ids) == len(set(ids)) == 4
    beyond = await client.get("/api/missions?offset=100", headers=world.headers("admin"))
    assert beyond.json()["items"] == [] and beyond.json()["total"] == 5
    for query in ("limit=0", "limit=501", "offset=-1", "limit=x"):
        reply = await client.get(f"/api/missions?{query}", headers=world.headers("admin"))
        assert reply.status_code == 422, query


async def test_every_viewer_reads_a_missions_rover_by_its_name(
    client: httpx.AsyncClient, world: World
) -> None:
    """Students and observers may list no rovers: the mission names its rover for them."""
    for role in ("student", "observer", "teacher"):
        listed = await client.get("/api/missions", headers=world.headers(role))
        mission = next(m for m in listed.json()["items"] if m["id"] == world.ids["M"])
        assert mission["rover_name"] == "R", role
        one = await client.get(f"/api/missions/{world.ids['M']}", headers=world.headers(role))
        assert one.json()["rover_name"] == "R", role


@pytest.mark.backends  # (the visibility's UNION and the count beside the page, on both)
async def test_each_roles_pages_add_up_to_its_whole_list(
    client: httpx.AsyncClient, world: World
) -> None:
    """A page of one mission at a time, for each role, walks its whole list in id order, each
    mission once (one the owner made for a class they are in is both theirs and their
    class's), every page telling the whole list's length."""
    ids = world.ids
    joined = await client.post(
        f"/api/classes/{ids['A']}/members",
        json={"user_id": world.user("owner").id},
        headers=world.headers("teacher"),
    )
    assert joined.status_code in (200, 201), joined.text
    body = mission_body(ids["mini"], ids["RO"], [ids["A"]], title="Ours")
    made = await client.post("/api/missions", json=body, headers=world.headers("owner"))
    assert made.status_code == 201, made.text
    for role in ("admin", "teacher", "student", "owner", "observer", "teacher2"):
        whole = (await client.get("/api/missions", headers=world.headers(role))).json()
        listed = [m["id"] for m in whole["items"]]
        assert listed == sorted(set(listed)) and whole["total"] == len(listed) > 0, role
        walked = []
        for offset in range(len(listed) + 1):
            page = await client.get(
                f"/api/missions?limit=1&offset={offset}", headers=world.headers(role)
            )
            assert page.json()["total"] == len(listed), (role, offset)
            walked += [m["id"] for m in page.json()["items"]]
        assert walked == listed, role
    mine = (await client.get("/api/missions", headers=world.headers("owner"))).json()["items"]
    assert {ids["MO"], made.json()["id"], ids["M"], ids["M_idle"]} == {m["id"] for m in mine}
