"""Stored commands are bounded per person and per run; a rover's frames and events too; what
is still queued when a run ends expires, is reported, and is not loaded again."""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable
from typing import Any

import httpx
import pytest
import websockets
from sqlalchemy import update

from server.core.database import Database
from server.link.hub import Hub
from server.runs.models import Run, RunStatus
from server.runtime import runtime_of
from tests.server.link.conftest import Peer, ThreadServer, World, link_app, stored_messages
from tests.waiting import eventually

TWIST = {"linear": {"x": 0.1, "y": 0, "z": 0}, "angular": {"x": 0, "y": 0, "z": 0}}


async def _statuses(peer: Peer, count: int) -> dict[str, dict[str, Any]]:
    replies = [await peer.recv_until(lambda f: f.get("op") == "status") for _ in range(count)]
    return {r["id"]: r for r in replies}


async def _at_least(count: int, counted: Awaitable[int]) -> bool:
    return await counted >= count


async def _end_run(world: World) -> None:
    db = Database(world.settings.resolved_database_url)
    try:
        async with db.transaction() as session:
            await session.execute(
                update(Run).where(Run.id == world.run_id).values(status=RunStatus.ended)
            )
    finally:
        await db.dispose()


async def test_a_person_s_rate_is_shared_by_all_their_sockets(world_factory: Any) -> None:
    world: World = await world_factory(
        settings_overrides={"link_user_commands_per_s": 0.01, "link_user_command_burst": 6.0}
    )
    tabs = [await Peer.connect(world.run_url(world.student)) for _ in range(3)]
    for tab in tabs:
        await tab.send({"op": "set_level", "level": "info"})
    for n in range(12):
        await tabs[n % 3].send({"op": "publish", "id": f"c{n}", "topic": "/cmd_vel", "msg": TWIST})
    replies: dict[str, dict[str, Any]] = {}
    for tab in tabs:
        replies |= await _statuses(tab, 4)
    accepted = [n for n in range(12) if replies[f"c{n}"]["level"] == "info"]
    assert len(accepted) == 6
    refused = [replies[f"c{n}"]["msg"] for n in range(12) if n not in accepted]
    assert all("over all your connections" in msg for msg in refused)
    assert len(await stored_messages(world)) == 6
    for tab in tabs:
        await tab.close()


async def test_bytes_in_flight_are_bounded_per_person(world_factory: Any) -> None:
    world: World = await world_factory(
        uplink_delay_s=60.0, settings_overrides={"link_user_bytes_in_flight": 4000}
    )
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    for n in range(40):  # about 200 bytes each: 20 fit
        await student.send({"op": "publish", "id": f"c{n}", "topic": "/cmd_vel", "msg": TWIST})
    replies = await _statuses(student, 40)
    accepted = [n for n in range(40) if replies[f"c{n}"]["level"] == "info"]
    assert 10 <= len(accepted) < 40
    assert accepted == list(range(len(accepted)))
    assert "on their way" in replies["c39"]["msg"]
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        script = await http.post(
            f"/api/runs/{world.run_id}/script",
            json={"text": "forward 1\n" * 50},
            headers=world.student.headers,
        )
    assert script.status_code == 429 and "on their way" in script.json()["detail"]
    await student.close()


async def test_sockets_per_person_are_bounded(
    world_factory: Any, monkeypatch: pytest.MonkeyPatch
) -> None:
    world: World = await world_factory(settings_overrides={"link_user_sockets": 2})
    open_tabs = [await Peer.connect(world.run_url(world.student)) for _ in range(2)]
    runs_read: list[int] = []
    ensure_run = Hub.ensure_run

    async def counted(hub: Hub, run_id: int, refresh: bool = False) -> Any:
        runs_read.append(run_id)
        return await ensure_run(hub, run_id, refresh)

    monkeypatch.setattr(Hub, "ensure_run", counted)
    third = await Peer.connect(world.run_url(world.student))
    with pytest.raises(websockets.ConnectionClosed) as closed:
        await third.recv()
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1013
    assert "at most 2" in closed.value.rcvd.reason
    assert runs_read == [], "a socket past the person's limit had the run read"
    monkeypatch.undo()
    await open_tabs[0].close()

    async def a_place_is_free() -> Peer | None:  # once the server has seen the tab go
        tab = await Peer.connect(world.run_url(world.student))
        try:  # (refused at once: the close may come before the subscribe is sent)
            await tab.send({"op": "subscribe", "topic": "/marsyard/link"})
            assert (await tab.recv())["topic"] == "/marsyard/link"
        except websockets.ConnectionClosed as refused:
            assert refused.rcvd is not None and refused.rcvd.code == 1013
            return None
        return tab

    again = await eventually(a_place_is_free, what="a freed place is free again", every_s=0.2)
    for tab in [open_tabs[1], again]:
        await tab.close()


async def test_what_waits_when_a_run_ends_expires_and_is_reported(world_factory: Any) -> None:
    # ended behind the server's back, so noticed by the fallback re-read: a short one
    world: World = await world_factory(
        {"changes_fallback_s": 0.5}, uplink_delay_s=0.0, downlink_delay_s=0.0
    )
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "warning"})
    # a service no rover offers: the call waits for its receiver
    await student.send({"op": "call_service", "id": "never", "service": "/nobody", "args": {}})

    async def stored_statuses() -> list[str]:
        return [m["status"] for m in await stored_messages(world)]

    assert await eventually(stored_statuses, what="the call is stored") == ["queued"]
    await _end_run(world)  # ended by another request or process
    report = await student.recv_until(lambda f: f.get("op") == "status")
    assert report["id"] == "never" and "expired" in report["msg"]

    async def marked() -> list[dict[str, Any]] | None:
        rows = await stored_messages(world)
        return rows if rows and rows[0]["status"] != "queued" else None

    rows = await eventually(marked, what="the expiry is written")
    assert [(m["status"], m["note"]) for m in rows] == [
        ("expired", "the run ended before it arrived")
    ]
    await student.close()


async def test_queued_commands_of_an_ended_run_are_not_reloaded(world_factory: Any) -> None:
    world: World = await world_factory(uplink_delay_s=0.0)
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        for _ in range(3):  # no rover connected: they wait for it
            sent = await http.post(
                f"/api/runs/{world.run_id}/script",
                json={"text": "forward 1\n"},
                headers=world.student.headers,
            )
            assert sent.status_code == 202
    world.extra["server"].stop()
    await _end_run(world)  # it ended while the server was down
    app = link_app(world.settings)
    server = ThreadServer(app)
    world.port = await asyncio.to_thread(server.start)
    try:
        assert runtime_of(app).hub.scheduler.in_flight(world.run_id) == []
        rows = await stored_messages(world)
        assert [m["status"] for m in rows] == ["expired"] * 3
        assert {m["note"] for m in rows} == {"the run ended before it arrived"}
    finally:
        server.stop()


async def test_a_rover_s_events_and_frames_are_rate_limited(world_factory: Any) -> None:
    world: World = await world_factory(
        uplink_delay_s=0.0,
        downlink_delay_s=0.0,
        settings_overrides={
            # a slow refill: what is stored is the burst, however long the sends take
            "link_rover_events_per_s": 0.01,
            "link_rover_event_burst": 10.0,
            "link_rover_frames_per_s": 1.0,
            "link_rover_frame_burst": 50.0,
        },
    )
    rover = await Peer.connect(world.rover_url())
    event = {"op": "publish", "topic": "/marsyard/events", "msg": {"kind": "log", "text": "x"}}
    for _ in range(30):
        await rover.send(event)

    async def stored_events() -> int:
        return len([m for m in await stored_messages(world) if m["topic"] == "/marsyard/events"])

    await eventually(lambda: _at_least(8, stored_events()), what="the burst of events is stored")
    assert await stored_events() <= 12
    with pytest.raises(websockets.ConnectionClosed) as closed:  # a flood ends the connection
        for _ in range(2000):
            await rover.send(event)
            await asyncio.sleep(0)
        await rover.recv()
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
    assert await stored_events() <= 14
    with pytest.raises(websockets.InvalidStatus):  # kept out a while, before any lookup
        await Peer.connect(world.rover_url())


async def test_a_flood_that_lets_a_frame_through_now_and_then_is_still_closed(
    world_factory: Any,
) -> None:
    # at up to 20 frames a second against a limit of 2 (a burst of 20), one frame in ten is
    # allowed: refusals in a row never pass a burst, yet the client sends ten times its
    # limit
    world: World = await world_factory(
        settings_overrides={"link_rover_frames_per_s": 2.0, "link_rover_frame_burst": 20.0}
    )
    rover = await Peer.connect(world.rover_url())
    status = {"op": "publish", "topic": "/marsyard/status", "msg": {"state": "ok"}}
    with pytest.raises(websockets.ConnectionClosed) as closed:
        for _ in range(400):  # 20 s at most; closed after a few seconds
            await rover.send(status)
            await asyncio.sleep(0.05)
        await rover.recv(within=3)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
    with pytest.raises(websockets.InvalidStatus):  # and kept out, like any flooder
        await Peer.connect(world.rover_url())


async def test_a_rover_that_reconnects_before_it_is_judged_flooding_is_still_closed(
    world_factory: Any,
) -> None:
    # each connection sends past its burst, short of the burst of refusals that is a flood,
    # then connects again: a new connection used to get a new burst and count its refusals
    # from nothing, so this went on for ever. A rover holds one connection at a time: its
    # connections together have one connection's burst, not two
    world: World = await world_factory(
        settings_overrides={"link_rover_frames_per_s": 0.001, "link_rover_frame_burst": 10.0}
    )
    frame = {"op": "subscribe", "topic": "/nowhere"}
    senders = runtime_of(world.extra["server"].app).hub.senders
    # the rover's burst accepted and 5 refused; then, on a new connection, 4 refused: it got
    # no new burst (9 refusals in all, short of the 10 that are a flood)
    for sent in (10 + 5, 4):
        rover = await Peer.connect(world.rover_url())
        for _ in range(sent):
            await rover.send(frame)
        await rover.close()
        # the server has handled all its frames once it lets the connection go (a newer
        # connection of the rover would replace it, and drop what it had not read yet)
        await eventually(lambda: senders.keys() == 0, what="the rover's connection is gone")
    rover = await Peer.connect(world.rover_url())
    with pytest.raises(websockets.ConnectionClosed) as closed:
        for _ in range(10):  # each refused: the second passes the burst of refusals
            await rover.send(frame)
        await rover.recv(within=30)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
    with pytest.raises(websockets.InvalidStatus):  # and kept out, like any flooder
        await Peer.connect(world.rover_url())


async def test_a_rover_over_its_frame_limit_for_a_moment_is_slowed_not_closed(
    world_factory: Any,
) -> None:
    world: World = await world_factory(
        uplink_delay_s=0.0,
        downlink_delay_s=0.0,
        settings_overrides={"link_rover_frames_per_s": 10.0, "link_rover_frame_burst": 10.0},
    )
    rover = await Peer.connect(world.rover_url())
    await rover.send({"op": "set_level", "level": "error"})
    await rover.send({"op": "subscribe", "topic": "/cmd_vel"})
    status = {"op": "publish", "topic": "/marsyard/status", "msg": {"state": "ok"}}
    for _ in range(14):  # at once: about 6 past the burst, fewer than the 10 a flood takes
        await rover.send(status)
    # some were dropped, and said so; the rover is still connected and gets its commands
    notice = await rover.recv_until(lambda f: f.get("op") == "status")
    assert "rate limit: too many frames" in notice["msg"]
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "publish", "id": "c1", "topic": "/cmd_vel", "msg": TWIST})
    command = await rover.recv_until(lambda f: f.get("topic") == "/cmd_vel", within=10)
    assert command["msg"]["linear"] == TWIST["linear"]
    await student.close()
    await rover.close()


async def test_a_flooding_viewer_is_closed_and_kept_out(world_factory: Any) -> None:
    world: World = await world_factory(
        settings_overrides={"link_viewer_frames_per_s": 1.0, "link_viewer_frame_burst": 20.0}
    )
    student = await Peer.connect(world.run_url(world.student))
    with pytest.raises(websockets.ConnectionClosed) as closed:
        for n in range(2000):
            await student.send({"op": "subscribe", "id": f"s{n}", "topic": "/odom"})
            await asyncio.sleep(0)
        await student.recv()
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
    with pytest.raises(websockets.InvalidStatus):  # the same token: refused before any lookup
        await Peer.connect(world.run_url(world.student))
    other = await Peer.connect(world.run_url(world.teacher))  # nobody else is kept out
    await other.send({"op": "subscribe", "topic": "/marsyard/link"})
    assert (await other.recv())["topic"] == "/marsyard/link"
    await other.close()


async def test_telemetry_on_a_delayed_downlink_is_held_within_a_budget(
    world_factory: Any,
) -> None:
    world: World = await world_factory(
        downlink_delay_s=60.0,
        settings_overrides={"link_run_telemetry_bytes_in_flight": 1_000_000},
    )
    rover = await Peer.connect(world.rover_url())
    picture = "x" * 100_000
    for n in range(40):  # 4 MB of pictures, a minute from arriving
        await rover.send(
            {
                "op": "publish",
                "topic": "/camera/front/image/compressed",
                "msg": {"n": n, "data": picture},
            }
        )
    # the rover's frames are taken in order: once this refusal comes, all 40 were
    await rover.send({"op": "set_level", "level": "error"})
    await rover.send({"op": "subscribe", "id": "barrier", "topic": "/odom"})
    await rover.recv_until(lambda f: f.get("id") == "barrier")
    quotas = runtime_of(world.extra["server"].app).hub.quotas
    held = await eventually(
        lambda: quotas.telemetry_bytes.get(world.run_id, 0), what="pictures are held"
    )
    assert 0 < held <= 1_000_000
    await rover.close()
