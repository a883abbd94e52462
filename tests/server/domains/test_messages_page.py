"""A run's messages list reads its page, how many messages the run has and who may see the
run in one statement (a page past the end in two): its edges (a run without messages, a
full page, a page past the end, one line) answer as any list does, and to everyone who
sees the run alike."""

from __future__ import annotations

import datetime as dt

import httpx
import pytest
from fastapi import FastAPI

from server.link.models import LinkMessage, MessageStatus
from server.link.scheduler import message_id_of
from server.link.schemas import LinkMessageList, LinkMessagePublic
from server.link.topics import Direction, Priority
from server.runtime import runtime_of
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


async def test_the_messages_list_sees_the_runs_a_run_page_sees(
    client: httpx.AsyncClient, world: World
) -> None:
    """The list asks SQL who sees the run (the runs list's condition), the run itself asks
    `runs.service.access_of`: to each person, of each run, both answer alike."""
    seen = 0
    for role in world.actors:
        for run in ("X", "Y", "Z"):
            path = f"/api/runs/{world.ids[run]}"
            detail = await client.get(path, headers=world.headers(role))
            listed = await client.get(f"{path}/messages", headers=world.headers(role))
            assert detail.status_code in (200, 404), (role, run, detail.text)
            assert listed.status_code == detail.status_code, (role, run, listed.text)
            seen += detail.status_code == 200
    assert 0 < seen < 3 * len(world.actors)  # (some see a run, some do not)


def _stored(run_id: int, user_id: int) -> list[LinkMessage]:
    """A message of each kind, in sending order: a command that expired unsent (no times but
    its sending, whole seconds), an event down under its sender's id delivered late, and the
    emergency stop (bypass) delivered."""
    at = dt.datetime(2026, 5, 1, 12, 0, 0, tzinfo=dt.UTC)
    common = {"run_id": run_id, "op": "publish", "payload": "{}", "size_bytes": 2}
    return [
        LinkMessage(
            **common,
            direction=Direction.up,
            seq=7,
            topic="/marsyard/script",
            priority=Priority.command,
            user_id=user_id,
            status=MessageStatus.expired,
            bypass=False,
            sent_at=at,
            note="the run ended before it arrived",
        ),
        LinkMessage(
            **common,
            direction=Direction.down,
            seq=12,
            topic="/marsyard/events",
            priority=Priority.event,
            client_id='ev-"1"',
            status=MessageStatus.late,
            bypass=False,
            sent_at=at + dt.timedelta(seconds=1, microseconds=500),
            departed_at=at + dt.timedelta(seconds=2),
            due_at=at + dt.timedelta(seconds=3, microseconds=250_000),
            delivered_at=at + dt.timedelta(seconds=40),
            note="",
        ),
        LinkMessage(
            **common,
            direction=Direction.up,
            seq=8,
            topic="/marsyard/estop",
            priority=Priority.command,
            user_id=user_id,
            status=MessageStatus.delivered,
            bypass=True,
            sent_at=at + dt.timedelta(seconds=5),
            departed_at=at + dt.timedelta(seconds=5),
            due_at=at + dt.timedelta(seconds=5),
            delivered_at=at + dt.timedelta(seconds=5, microseconds=1),
            note="",
        ),
    ]


async def test_each_message_is_listed_as_the_schema_writes_its_stored_row(
    app: FastAPI, client: httpx.AsyncClient, world: World
) -> None:
    """The list writes its items from plain columns (the run's id the one asked for, not a
    column): to the byte, the page is what `LinkMessageList` writes of the stored messages,
    each field as the message has it, on both lines."""
    run_id = world.ids["X"]
    async with runtime_of(app).db.transaction() as session:
        messages = _stored(run_id, world.ids["student"])
        session.add_all(messages)
        await session.flush()
        expected = LinkMessageList(
            items=[
                LinkMessagePublic(
                    id=m.id,
                    message_id=message_id_of(run_id, m.direction, m.seq),
                    run_id=m.run_id,
                    direction=m.direction,
                    seq=m.seq,
                    op=m.op,
                    topic=m.topic,
                    priority=m.priority,
                    client_id=m.client_id,
                    user_id=m.user_id,
                    size_bytes=m.size_bytes,
                    status=m.status,
                    late=m.status is MessageStatus.late,
                    expired=m.status is MessageStatus.expired,
                    bypass=m.bypass,
                    sent_at=m.sent_at,
                    departed_at=m.departed_at,
                    due_at=m.due_at,
                    delivered_at=m.delivered_at,
                    note=m.note,
                )
                for m in messages
            ],
            total=len(messages),
            offset=0,
            limit=50,
        )
    reply = await client.get(f"/api/runs/{run_id}/messages", headers=world.headers("observer"))
    assert reply.status_code == 200, reply.text
    assert reply.content == expected.model_dump_json().encode()
    down = await client.get(
        f"/api/runs/{run_id}/messages",
        params={"direction": "down"},
        headers=world.headers("teacher"),
    )
    assert [item["message_id"] for item in down.json()["items"]] == [f"r{run_id}d12"]
