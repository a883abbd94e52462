"""A run's messages list reads its page, how many messages the run has and who may see the
run in one statement (a page past the end in two): its edges (a run without messages, a
full page, a page past the end, one line) answer as any list does, and to everyone who
sees the run alike."""

from __future__ import annotations

import httpx
import pytest
from fastapi import FastAPI

from tests.server.conftest import statements_run
from tests.server.domains.conftest import World

pytestmark = pytest.mark.backends

SCRIPTS = 3
# those who see run X (the student's, on mission M, which class O observes)
SEEING = ("student", "teacher", "admin", "observer")


async def _page(
    client: httpx.AsyncClient, world: World, role: str, **params: object
) -> dict[str, object]:
    reply = await client.get(
        f"/api/runs/{world.ids['X']}/messages", params=params, headers=world.headers(role)
    )
    assert reply.status_code == 200, (role, params, reply.text)
    return reply.json()


async def test_messages_pages_at_their_edges_for_everyone_who_sees_the_run(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    for role in SEEING:  # a run without messages: an empty list, at and past its end
        assert (await _page(client, world, role))["items"] == []
        assert (await _page(client, world, role))["total"] == 0
        assert (await _page(client, world, role, offset=3))["total"] == 0
    for _ in range(SCRIPTS):
        sent = await client.post(
            f"/api/runs/{world.ids['X']}/script",
            json={"text": "forward 0.5\n"},
            headers=world.headers("student"),
        )
        assert sent.status_code == 202, sent.text

    whole = await _page(client, world, "student")
    assert whole["total"] == len(whole["items"]) == SCRIPTS
    ids = [item["id"] for item in whole["items"]]
    for role in SEEING:
        assert await _page(client, world, role) == whole, role
        for offset, limit in ((0, 1), (1, 1), (SCRIPTS - 1, 5), (SCRIPTS, 5), (SCRIPTS + 2, 5)):
            page = await _page(client, world, role, offset=offset, limit=limit)
            assert page["total"] == SCRIPTS, (role, offset, limit, page)
            assert [item["id"] for item in page["items"]] == ids[offset : offset + limit]
        up = await _page(client, world, role, direction="up")
        assert up["items"] == whole["items"]  # scripts go up
        down = await _page(client, world, role, direction="down", offset=1)
        assert down["items"] == [] and down["total"] == 0, down

    # the credential's statement, then the page with its count and its access check (a
    # full page too: a run page polls its newest page, full once the run is long), and
    # for a page past the end, the count and the access check alone
    for params, expected in (({}, 2), ({"limit": 1}, 2), ({"offset": SCRIPTS + 2}, 3)):
        with statements_run(app) as seen:
            await _page(client, world, "observer", **params)
        assert len(seen) == expected, (params, seen)


async def test_the_messages_of_a_run_out_of_sight_or_of_none_are_not_found(
    client: httpx.AsyncClient, world: World
) -> None:
    for role in ("student2", "student3", "owner", "teacher2"):
        for params in ({}, {"offset": 5}, {"direction": "up"}):
            reply = await client.get(
                f"/api/runs/{world.ids['X']}/messages",
                params=params,
                headers=world.headers(role),
            )
            assert reply.status_code == 404, (role, params, reply.text)
    reply = await client.get("/api/runs/999999/messages", headers=world.headers("admin"))
    assert reply.status_code == 404, reply.text
