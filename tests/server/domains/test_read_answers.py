"""Each read answers exactly the JSON its public schema gives: the reads serialize rows
straight to JSON (no model built per item), so here every answer, for each role that reads
it, is parsed by its schema and written again, and must come back byte for byte: the same
fields in the same order, dates as the schema writes them (`...Z`), windows with both lines,
floats as floats. And a list shows what each role may see, no more."""

from __future__ import annotations

from typing import Any

import httpx
import pytest
from fastapi import FastAPI
from fastapi.routing import APIRoute
from pydantic import TypeAdapter

from server.accounts.schemas import UserList
from server.classes.schemas import ClassList, MemberList
from server.link.schemas import LinkMessageList
from server.missions.schemas import MissionList
from server.rovers.schemas import RoverList
from server.runs.schemas import RunDetail, RunList
from server.yards.schemas import YardList
from tests.server.domains.conftest import World

# the lists gather their rows' class links in SQL: on both backends
pytestmark = pytest.mark.backends

ROLES = ("admin", "teacher", "student", "owner", "observer", "teacher2")

# (the read, with "{name}" for an id of the world, and its schema)
READS: list[tuple[str, Any]] = [
    ("/api/missions", MissionList),
    ("/api/classes", ClassList),
    ("/api/classes/{A}/members", MemberList),
    ("/api/rovers", RoverList),
    ("/api/yards", YardList),
    ("/api/runs", RunList),
    ("/api/runs/{X}", RunDetail),
    ("/api/runs/{X}/messages", LinkMessageList),
    ("/api/users", UserList),
]


def _as_the_schema_writes_it(schema: Any, body: bytes) -> bytes:
    adapter = TypeAdapter(schema)
    return adapter.dump_json(adapter.validate_python(_by_alias_free(schema, body)))


def _by_alias_free(schema: Any, body: bytes) -> Any:
    """The answer as the schema's validation takes it (a yard's `map` read as `document`)."""
    value = TypeAdapter(Any).validate_json(body)
    if schema is YardList:
        for item in value["items"]:
            item["document"] = item.pop("map")
    return value


async def _drive_a_little(client: httpx.AsyncClient, world: World) -> None:
    """A script on run X's uplink, so that its messages list is not empty."""
    sent = await client.post(
        f"/api/runs/{world.ids['X']}/script",
        json={"text": "forward 0.5\n"},
        headers=world.headers("student"),
    )
    assert sent.status_code == 202, sent.text


@pytest.mark.parametrize(("path", "schema"), READS)
async def test_each_read_is_its_schema_json_byte_for_byte(
    client: httpx.AsyncClient, world: World, path: str, schema: Any
) -> None:
    await _drive_a_little(client, world)
    answered = 0
    for role in ROLES:
        reply = await client.get(path.format(**world.ids), headers=world.headers(role))
        if reply.status_code == 404:  # outside this role's scope (the matrix pins which)
            continue
        assert reply.status_code == 200, (path, role, reply.text)
        assert reply.headers["content-type"] == "application/json"
        assert reply.content == _as_the_schema_writes_it(schema, reply.content), (path, role)
        items = reply.json().get("items", [reply.json()])
        answered += len(items)
    assert answered > 0, f"{path} showed nothing to any role"


async def test_a_mission_with_one_window_lists_both_lines_and_float_seconds(
    client: httpx.AsyncClient, world: World
) -> None:
    """A window sent with whole seconds and one line lists as the schema has it: both lines
    (the other null, always open) and every second a float."""
    mission = await client.patch(
        f"/api/missions/{world.ids['M']}",
        json={"windows": {"up": {"period_s": 600, "open_s": 300}}},
        headers=world.headers("teacher"),
    )
    assert mission.status_code == 200, mission.text
    listed = await client.get("/api/missions", headers=world.headers("teacher"))
    assert listed.status_code == 200
    text = listed.text
    assert '"windows":{"up":{"period_s":600.0,"open_s":300.0,"offset_s":0.0},"down":null}' in text
    alone = await client.get(f"/api/missions/{world.ids['M']}", headers=world.headers("teacher"))
    item = next(m for m in listed.json()["items"] if m["id"] == world.ids["M"])
    assert item == alone.json()


def _ids(page: dict[str, Any]) -> set[int]:
    return {item["id"] for item in page["items"]}


async def _listed(client: httpx.AsyncClient, world: World, role: str, path: str) -> set[int]:
    reply = await client.get(path, headers=world.headers(role))
    assert reply.status_code == 200, (path, role, reply.text)
    return _ids(reply.json())


async def test_missions_and_runs_lists_show_each_role_its_own(
    client: httpx.AsyncClient, world: World
) -> None:
    ids = world.ids
    missions = {role: await _listed(client, world, role, "/api/missions") for role in ROLES}
    # a teacher: the school's; a student: their classes'; an observer: observed ones only
    assert {ids["M"], ids["M2"], ids["M_idle"], ids["MO"]} <= missions["teacher"]
    assert ids["M_2"] not in missions["teacher"]
    assert ids["M_2"] in missions["teacher2"] and ids["M"] not in missions["teacher2"]
    assert {ids["M"], ids["M_idle"]} <= missions["student"]
    assert ids["M2"] not in missions["student"] and ids["M_2"] not in missions["student"]
    assert missions["observer"] == {ids["M"]}
    assert missions["admin"] >= missions["teacher"] | missions["teacher2"]
    runs = {role: await _listed(client, world, role, "/api/runs") for role in ROLES}
    assert runs["student"] == {ids["X"]}
    assert {ids["X"], ids["Y"]} <= runs["teacher"] and ids["Z"] not in runs["teacher"]
    assert runs["teacher2"] == {ids["Z"]}
    assert runs["observer"] == {ids["X"]}
    assert runs["admin"] >= {ids["X"], ids["Y"], ids["Z"]}


async def test_a_run_names_its_driver_rover_and_yard(
    client: httpx.AsyncClient, world: World
) -> None:
    reply = await client.get(f"/api/runs/{world.ids['X']}", headers=world.headers("observer"))
    assert reply.status_code == 200, reply.text
    run = reply.json()
    student = world.user("student")
    assert run["driver_name"] == (student.display_name or student.username)
    assert run["rover_name"] == "R" and run["yard_id"] == world.ids["mini"]
    assert run["ws_path"] == f"/ws/runs/{world.ids['X']}"
    listed = await client.get("/api/runs", headers=world.headers("observer"))
    assert listed.json()["items"] == [{k: v for k, v in run.items() if k != "yard_id"}]


def test_the_schemas_pinned_here_are_the_routes_response_models(app: FastAPI) -> None:
    """(the round trip above is only as good as its schema: it is what the OpenAPI names)"""
    models = {
        route.path: route.response_model
        for route in app.routes
        if isinstance(route, APIRoute) and "GET" in route.methods
    }
    for path, schema in READS:
        route_path = path.replace("{A}", "{class_id}").replace("{X}", "{run_id}")
        assert models[route_path] is schema, route_path


async def test_class_members_are_shown_to_those_who_see_the_class_only(
    client: httpx.AsyncClient, world: World
) -> None:
    """Who may see the class is read with its page of members: an empty page (an empty
    class, or past the end) must decide the same as a full one."""
    ids = world.ids
    members_of_a = f"/api/classes/{ids['A']}/members"

    async def status(role: str, path: str) -> int:
        return (await client.get(path, headers=world.headers(role))).status_code

    # class A has members: its teacher and its student see them, others of no standing not
    assert await status("teacher", members_of_a) == 200
    assert await status("student", members_of_a) == 200
    assert await status("teacher2", members_of_a) == 404
    assert await status("observer", members_of_a) == 404
    # past the end: the same answer, and the whole list's length
    past = await client.get(f"{members_of_a}?offset=1000", headers=world.headers("student"))
    assert past.status_code == 200
    assert past.json()["items"] == [] and past.json()["total"] > 0
    assert await status("teacher2", f"{members_of_a}?offset=1000") == 404
    # an empty class: its teacher sees an empty list, another school's teacher nothing
    made = await client.post(
        "/api/classes", json={"name": "Empty class"}, headers=world.headers("teacher")
    )
    assert made.status_code == 201, made.text
    members_of_empty = f"/api/classes/{made.json()['id']}/members"
    empty = await client.get(members_of_empty, headers=world.headers("teacher"))
    assert empty.status_code == 200
    assert empty.json() == {"items": [], "total": 0, "offset": 0, "limit": 50}
    assert await status("teacher2", members_of_empty) == 404
    assert await status("student", members_of_empty) == 404
    assert await status("teacher", f"/api/classes/{2**31 - 1}/members") == 404
