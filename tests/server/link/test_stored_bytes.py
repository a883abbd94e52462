"""What one person or one rover can add to the database in a while is bounded in bytes, and a
rover that reconnects starts no new burst of events."""

from __future__ import annotations

from typing import Any

from tests.server.link.conftest import Peer, World, stored_messages
from tests.waiting import eventually

TWIST = {"linear": {"x": 0.1, "y": 0, "z": 0}, "angular": {"x": 0, "y": 0, "z": 0}}
EVENT = {"op": "publish", "topic": "/marsyard/events", "msg": {"kind": "log", "text": "x"}}


async def test_a_person_s_stored_bytes_a_second_are_bounded(world_factory: Any) -> None:
    # commands delivered at once hold nothing in flight; the bytes a second still count
    world: World = await world_factory(
        uplink_delay_s=0.0,
        settings_overrides={
            "link_user_stored_bytes_per_s": 1.0,
            "link_user_stored_bytes_burst": 2000.0,
        },
    )
    rover = await Peer.connect(world.rover_url())
    await rover.send({"op": "subscribe", "topic": "/cmd_vel"})
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    padded = {**TWIST, "note": "p" * 300}  # about 400 bytes a command: 4 or 5 fit
    for n in range(20):
        await student.send({"op": "publish", "id": f"c{n}", "topic": "/cmd_vel", "msg": padded})
    replies = [await student.recv_until(lambda f: f.get("op") == "status") for _ in range(20)]
    by_id = {r["id"]: r for r in replies}
    accepted = [n for n in range(20) if by_id[f"c{n}"]["level"] == "info"]
    assert 3 <= len(accepted) <= 5
    assert accepted == list(range(len(accepted)))
    assert "bytes of commands a second" in by_id["c19"]["msg"]
    assert len(await stored_messages(world)) == len(accepted)
    await student.close()
    await rover.close()


async def test_a_rover_that_reconnects_starts_no_new_burst_of_events(world_factory: Any) -> None:
    world: World = await world_factory(
        uplink_delay_s=0.0,
        downlink_delay_s=0.0,
        settings_overrides={"link_rover_events_per_s": 0.01, "link_rover_event_burst": 5.0},
    )

    async def events_stored() -> int:
        return len([m for m in await stored_messages(world) if m["topic"] == "/marsyard/events"])

    async def burst_stored() -> bool:
        return await events_stored() >= 5

    for _attempt in range(3):  # each connection a burst's worth, below the frame limits
        rover = await Peer.connect(world.rover_url())
        await rover.send({"op": "set_level", "level": "error"})
        for n in range(8):
            await rover.send({**EVENT, "id": f"e{_attempt}.{n}"})
        await rover.recv_until(lambda f: f.get("op") == "status" and f.get("level") == "error")
        await rover.close()
    await eventually(burst_stored, what="the first burst is stored")
    assert await events_stored() == 5


async def test_a_rover_s_event_bytes_a_second_are_bounded(world_factory: Any) -> None:
    world: World = await world_factory(
        uplink_delay_s=0.0,
        downlink_delay_s=0.0,
        settings_overrides={
            "link_rover_event_bytes_per_s": 1.0,
            "link_rover_event_bytes_burst": 4000.0,
        },
    )
    rover = await Peer.connect(world.rover_url())
    await rover.send({"op": "set_level", "level": "error"})
    big = {"op": "publish", "topic": "/marsyard/events", "msg": {"kind": "log", "text": "x" * 1200}}
    for n in range(10):  # about 1270 bytes each: 3 fit
        await rover.send({**big, "id": f"e{n}"})
    refusal = await rover.recv_until(lambda f: f.get("op") == "status" and f.get("id") == "e9")
    assert "bytes of events a second" in refusal["msg"]
    huge = {
        "op": "publish",
        "topic": "/marsyard/events",
        "msg": {"kind": "log", "text": "y" * 5000},
    }
    await rover.send({**huge, "id": "huge"})
    refusal = await rover.recv_until(lambda f: f.get("op") == "status" and f.get("id") == "huge")
    assert "an event holds at most" in refusal["msg"]

    async def three_stored() -> bool:
        rows = await stored_messages(world)
        return len([m for m in rows if m["topic"] == "/marsyard/events"]) >= 3

    await eventually(three_stored, what="the events within the bytes budget are stored")
    rows = [m for m in await stored_messages(world) if m["topic"] == "/marsyard/events"]
    assert len(rows) == 3
    await rover.close()
