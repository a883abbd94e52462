"""The write path of a run, as the REST API takes it: a script upload reads its run once (the
hub takes the link the request read, and a run's lines that never carried a message are
resumed with one statement), a run started through the API is held by the hub with its empty
lines before the answer (its first script reads no lines), and a run ended through the API is
ended in the hub before the answer (its uplink expires at once, not when the change event
comes). Start and end write their row below the ORM: their change events still name it.
The hub's index of its active runs (what the pose and picture recorders follow, and where a
change event's runs are looked up) follows both at once."""

from __future__ import annotations

from collections.abc import Callable, Iterator
from contextlib import contextmanager
from typing import Any

import httpx
from sqlalchemy import event

from server.core.change_events import Change, channel_of
from server.link.models import MessageStatus
from server.link.topics import Direction
from server.runs.models import RunStatus
from server.runtime import runtime_of
from tests.server.link.conftest import World
from tests.server.link.test_hub_changes import NEVER_S, hub_of, status_of
from tests.waiting import eventually

SCRIPT = {"text": "goto 3 1\nface 10\ncapture"}


@contextmanager
def statements(world: World) -> Iterator[list[str]]:
    """The SQL statements the served app's engine runs meanwhile (on the server's thread)."""
    seen: list[str] = []

    def note(*args: Any) -> None:
        seen.append(" ".join(args[2].split()))  # (conn, cursor, statement, ...)

    engine = runtime_of(world.extra["server"].app).db.engine.sync_engine
    event.listen(engine, "before_cursor_execute", note)
    try:
        yield seen
    finally:
        event.remove(engine, "before_cursor_execute", note)


def reads_of(seen: list[str], table: str) -> list[str]:
    return [s for s in seen if s.startswith("SELECT") and f"FROM {table} " in f"{s} "]


async def test_the_first_script_of_a_run_reads_the_run_once_and_its_fresh_lines_once(
    world_factory: Callable[..., Any],
) -> None:
    world: World = await world_factory({"changes_fallback_s": NEVER_S}, uplink_delay_s=60.0)
    hub = hub_of(world)
    assert hub.cached_run(world.run_id) is None  # nobody has held the run yet
    async with httpx.AsyncClient(base_url=world.http, timeout=15) as http:
        path = f"/api/runs/{world.run_id}/script"
        with statements(world) as seen:
            first = await http.post(path, json=SCRIPT, headers=world.student.headers)
        assert first.status_code == 202, first.text
        assert first.json()["seq"] == 1
        assert len(reads_of(seen, "runs")) == 1, seen  # the request's own read
        assert len(reads_of(seen, "link_messages")) == 1, seen  # its lines: none carried any
        assert hub.scheduler.has_line(world.run_id, Direction.up)
        assert hub.scheduler.has_line(world.run_id, Direction.down)

        second = await http.post(path, json=SCRIPT, headers=world.student.headers)
        assert second.status_code == 202, second.text
        assert second.json()["seq"] == 2
        messages = await http.get(
            f"/api/runs/{world.run_id}/messages", headers=world.student.headers
        )
        assert messages.status_code == 200, messages.text
        stored = [(m["seq"], m["status"]) for m in messages.json()["items"]]
        assert stored == [(1, MessageStatus.queued.value), (2, MessageStatus.queued.value)]


async def test_a_run_ended_through_the_api_is_ended_in_the_hub_before_the_answer(
    world_factory: Callable[..., Any],
) -> None:
    world: World = await world_factory({"changes_fallback_s": NEVER_S}, uplink_delay_s=60.0)
    hub = hub_of(world)
    async with httpx.AsyncClient(base_url=world.http, timeout=15) as http:
        sent = await http.post(
            f"/api/runs/{world.run_id}/script", json=SCRIPT, headers=world.student.headers
        )
        assert sent.status_code == 202, sent.text
        assert status_of(hub, world.run_id) is RunStatus.active
        assert hub.scheduler.lines[(world.run_id, Direction.up)].in_flight

        ended = await http.post(f"/api/runs/{world.run_id}/end", headers=world.student.headers)
        assert ended.status_code == 200, ended.text
        assert ended.json()["status"] == RunStatus.ended.value
        # taken from the request itself: no waiting for the change event
        assert status_of(hub, world.run_id) is RunStatus.ended
        assert world.run_id not in hub.active  # what the recorders follow
        assert not hub.scheduler.lines[(world.run_id, Direction.up)].in_flight

        async def expired() -> bool:
            reply = await http.get(
                f"/api/runs/{world.run_id}/messages", headers=world.student.headers
            )
            return [m["status"] for m in reply.json()["items"]] == ["expired"]

        await eventually(expired, what="the script is stored as expired")


async def test_a_run_started_through_the_api_is_held_with_empty_lines_before_the_answer(
    world_factory: Callable[..., Any],
) -> None:
    world: World = await world_factory({"changes_fallback_s": NEVER_S}, uplink_delay_s=60.0)
    hub = hub_of(world)
    changes: list[Change] = []
    hub.bus.subscribe(channel_of("runs"), lambda frame, _thin: changes.append(Change.parse(frame)))
    async with httpx.AsyncClient(base_url=world.http, timeout=15) as http:
        ended = await http.post(f"/api/runs/{world.run_id}/end", headers=world.student.headers)
        assert ended.status_code == 200, ended.text
        await eventually(
            lambda: Change("runs", frozenset({world.run_id})) in changes,
            what="the end's change event names the run",
        )

        with statements(world) as seen:
            started = await http.post(
                f"/api/missions/{world.mission_id}/runs", headers=world.student.headers
            )
        assert started.status_code == 201, started.text
        run_id = started.json()["id"]
        assert started.json()["status"] == RunStatus.active.value
        # SQLite prepares a statement on runs again at each execution where a bound status
        # could decide the partial index: the status is written out in it
        assert not [s for s in seen if "runs.status = ?" in s or "status != ?" in s], seen
        # held from the request itself, its lines too: no waiting for the change event
        assert status_of(hub, run_id) is RunStatus.active
        assert run_id in hub.active and world.run_id not in hub.active  # (the first ended)
        assert hub.scheduler.has_line(run_id, Direction.up)
        assert hub.scheduler.has_line(run_id, Direction.down)
        await eventually(
            lambda: Change("runs", frozenset({run_id})) in changes,
            what="the start's change event names the run",
        )

        path = f"/api/runs/{run_id}/script"
        with statements(world) as seen:
            first = await http.post(path, json=SCRIPT, headers=world.student.headers)
        assert first.status_code == 202, first.text
        assert first.json()["seq"] == 1
        assert reads_of(seen, "link_messages") == [], seen  # its lines were held already

        with statements(world) as seen:
            again = await http.post(f"/api/runs/{run_id}/end", headers=world.student.headers)
        assert again.status_code == 200, again.text
        assert again.json()["status"] == RunStatus.ended.value
        assert again.json()["rover_name"] == started.json()["rover_name"]
        # the driver's end: one UPDATE that returns the run, no read of it first
        assert len([s for s in seen if s.startswith("UPDATE runs ")]) == 1, seen
        assert not [s for s in seen if "AS driver_name" in s], seen  # (the run's row, read)
        assert status_of(hub, run_id) is RunStatus.ended
        assert run_id not in hub.active
        twice = await http.post(f"/api/runs/{run_id}/end", headers=world.student.headers)
        assert twice.status_code == 409, twice.text

        async def expired() -> bool:
            reply = await http.get(f"/api/runs/{run_id}/messages", headers=world.student.headers)
            return [m["status"] for m in reply.json()["items"]] == ["expired"]

        await eventually(expired, what="the script is stored as expired")
