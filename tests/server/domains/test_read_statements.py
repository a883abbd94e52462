"""Every read a page loads answers with a bounded number of SQL statements, whatever the
number of rows it lists: no read loads its rows' relations one row at a time (an N+1)."""

from __future__ import annotations

import httpx
from fastapi import FastAPI

from tests.server.conftest import statements_run
from tests.server.domains.conftest import World, mission_body

# the change counters (the credential and its user are then cached: the first request
# below reads them), the page, and one more: what the page hangs on (its class, its run) or
# what its rows name (missions' class links, runs' drivers and rovers); a count comes on top
# only for a full page (these are not full)
MAX_STATEMENTS = 3


async def count_statements(
    app: FastAPI, client: httpx.AsyncClient, world: World, path: str
) -> tuple[int, int]:
    """(statements, items listed) of the teacher's GET `path`."""
    with statements_run(app) as seen:
        reply = await client.get(path, headers=world.headers("teacher"))
    assert reply.status_code == 200, reply.text
    body = reply.json()
    return len(seen), len(body["items"]) if "items" in body else 1


async def grow(client: httpx.AsyncClient, world: World, extra: int) -> None:
    """`extra` more of everything the teacher lists: students in class A, rovers, missions
    on them, and a finished run on each."""
    teacher, ids = world.headers("teacher"), world.ids
    for i in range(extra):
        user = await client.post(
            "/api/users",
            json={"username": f"grown-{i}", "password": "a long password", "role": "student"},
            headers=teacher,
        )
        assert user.status_code == 201, user.text
        added = await client.post(
            f"/api/classes/{ids['A']}/members", json={"user_id": user.json()["id"]}, headers=teacher
        )
        assert added.status_code == 201, added.text
        rover = await client.post(
            "/api/rovers", json={"name": f"grown-{i}", "yard_id": ids["mini"]}, headers=teacher
        )
        assert rover.status_code == 201, rover.text
        body = mission_body(ids["mini"], rover.json()["id"], [ids["A"]], title=f"Grown {i}")
        mission = await client.post("/api/missions", json=body, headers=teacher)
        assert mission.status_code == 201, mission.text
        run = await client.post(f"/api/missions/{mission.json()['id']}/runs", headers=teacher)
        assert run.status_code == 201, run.text
        ended = await client.post(f"/api/runs/{run.json()['id']}/end", headers=teacher)
        assert ended.status_code == 200, ended.text


async def test_every_read_answers_in_a_bounded_number_of_statements(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    ids = world.ids
    paths = [
        "/api/me",
        "/api/missions",
        "/api/classes",
        f"/api/classes/{ids['A']}/members",
        "/api/users",
        "/api/rovers",
        "/api/yards",
        "/api/runs",
        f"/api/runs/{ids['X']}",
        f"/api/runs/{ids['X']}/messages",
    ]
    # the teacher's credential read once, and cached (what it costs: test_credential_cache)
    assert (await client.get("/api/me", headers=world.headers("teacher"))).status_code == 200
    before = {path: await count_statements(app, client, world, path) for path in paths}
    await grow(client, world, 6)
    after = {path: await count_statements(app, client, world, path) for path in paths}
    for path in paths:
        assert after[path][0] <= MAX_STATEMENTS, (path, after[path])
        assert after[path][0] == before[path][0], (path, before[path], after[path])
    # the lists did grow, so the equal counts above are about more rows
    for path in ("/api/missions", f"/api/classes/{ids['A']}/members", "/api/users", "/api/runs"):
        assert after[path][1] >= before[path][1] + 6, (path, before[path], after[path])


async def test_a_full_page_counts_the_list_and_a_partial_one_knows_its_length(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    """`total` is the length of the whole list on every page: counted for a full page or
    one past the end, the page's own end otherwise."""
    teacher = world.headers("teacher")
    for path in ("/api/missions", "/api/users", "/api/rovers", "/api/runs", "/api/classes"):
        whole = (await client.get(path, headers=teacher)).json()
        total = whole["total"]
        assert total == len(whole["items"]) >= 2, (path, whole)
        for offset, limit in ((0, 1), (1, 1), (total - 1, 1), (total, 5), (total + 3, 5), (1, 500)):
            page = await client.get(
                path, params={"offset": offset, "limit": limit}, headers=teacher
            )
            assert page.status_code == 200, page.text
            body = page.json()
            assert body["total"] == total, (path, offset, limit, body)
            assert [item["id"] for item in body["items"]] == [
                item["id"] for item in whole["items"][offset : offset + limit]
            ]
