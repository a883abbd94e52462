"""Every kind of bad frame gets a status error carrying its id; the link keeps working after."""

from __future__ import annotations

from typing import Any

import httpx
import pytest

from tests.server.link.conftest import Peer, World

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends

TWIST = {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}


async def _error_for(peer: Peer, frame: dict[str, Any] | str, frame_id: str) -> dict[str, Any]:
    await peer.send(frame)
    reply = await peer.recv_until(lambda f: f.get("op") == "status" and f.get("id") == frame_id)
    assert reply["level"] == "error", reply
    return reply


async def _still_works(peer: Peer, frame_id: str) -> None:
    await peer.send({"op": "publish", "id": frame_id, "topic": "/cmd_vel", "msg": TWIST})
    ack = await peer.recv_until(lambda f: f.get("id") == frame_id)
    assert ack["level"] == "info" and ack["msg"] == "queued", ack


async def _stored(world: World) -> list[dict[str, Any]]:
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        reply = await http.get(f"/api/runs/{world.run_id}/messages", headers=world.teacher.headers)
    items: list[dict[str, Any]] = reply.json()["items"]
    return items


BAD_FRAMES: list[tuple[str, dict[str, Any] | str, str]] = [
    (
        "malformed",
        '{"op": "publish", "id": "bad-json", "topic": "/cmd_vel", "msg": {',
        "malformed JSON",
    ),
    ("unknown op", {"op": "teleport", "id": "bad-op"}, "unknown op"),
    ("missing op", {"id": "no-op", "topic": "/cmd_vel"}, "missing field 'op'"),
    ("missing topic", {"op": "publish", "id": "no-topic", "msg": TWIST}, "missing field 'topic'"),
    ("missing msg", {"op": "publish", "id": "no-msg", "topic": "/cmd_vel"}, "missing field 'msg'"),
    (
        "msg not object",
        {"op": "publish", "id": "msg-list", "topic": "/cmd_vel", "msg": [1]},
        "object",
    ),
    ("topic not string", {"op": "subscribe", "id": "topic-int", "topic": 5}, "must be a string"),
    (
        "bad twist field",
        {"op": "publish", "id": "bad-twist", "topic": "/cmd_vel", "msg": {"linear": {"x": "fast"}}},
        "linear.x",
    ),
    (
        "throttle type",
        {"op": "subscribe", "id": "thr", "topic": "/odom", "throttle_rate": "x"},
        "throttle",
    ),
    (
        "student publishes odom",
        {"op": "publish", "id": "odom", "topic": "/odom", "msg": {}},
        "not a topic",
    ),
    (
        "student advertises odom",
        {"op": "advertise", "id": "adv", "topic": "/odom", "type": "x"},
        "not a topic",
    ),
    (
        "subscribe to a command",
        {"op": "subscribe", "id": "sub-cmd", "topic": "/cmd_vel"},
        "not a topic",
    ),
    (
        "viewer serves",
        {"op": "advertise_service", "id": "srv", "service": "/x", "type": "t"},
        "may not",
    ),
]


async def test_each_bad_frame_answered_and_link_still_works(world: World) -> None:
    """One connection through every case: each reply names the problem and carries the id."""
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    for n, (case, frame, fragment) in enumerate(BAD_FRAMES):
        frame_id = "bad-json" if isinstance(frame, str) else frame["id"]
        reply = await _error_for(student, frame, frame_id)
        assert fragment in reply["msg"], (case, reply)
        await _still_works(student, f"after-{n}")
    stored = await _stored(world)
    # only the good commands were stored: the bad frames changed nothing
    assert [row["client_id"] for row in stored] == [f"after-{n}" for n in range(len(BAD_FRAMES))]
    await student.close()


async def test_oversized_frame_refused_with_its_id(world: World) -> None:
    student = await Peer.connect(world.run_url(world.student), max_size=None)
    await student.send({"op": "set_level", "level": "info"})
    big = {"op": "publish", "id": "huge", "topic": "/cmd_vel", "msg": {"pad": "x" * 70_000}}
    reply = await _error_for(student, big, "huge")
    assert "too large" in reply["msg"] and "65536" in reply["msg"]
    await _still_works(student, "after-big")
    await student.close()


async def test_observer_may_not_publish(world: World) -> None:
    observer = await Peer.connect(world.run_url(world.observer))
    await observer.send({"op": "set_level", "level": "info"})
    reply = await _error_for(
        observer, {"op": "publish", "id": "obs", "topic": "/cmd_vel", "msg": TWIST}, "obs"
    )
    assert "observers may not publish" in reply["msg"]
    await observer.send({"op": "subscribe", "id": "s", "topic": "/marsyard/link"})
    state = await observer.recv_until(lambda f: f.get("topic") == "/marsyard/link")
    assert state["msg"]["uplink"]["delay_s"] == 2.0
    assert await _stored(world) == []
    await observer.close()


async def test_flood_is_refused_message_by_message(world_factory: Any) -> None:
    world: World = await world_factory(
        settings_overrides={"link_commands_per_s": 0.01, "link_command_burst": 5.0}
    )
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    for n in range(20):
        await student.send({"op": "publish", "id": f"f{n}", "topic": "/cmd_vel", "msg": TWIST})
    replies = [await student.recv() for _ in range(20)]
    by_id = {r["id"]: r for r in replies}
    accepted = [n for n in range(20) if by_id[f"f{n}"]["level"] == "info"]
    refused = [n for n in range(20) if by_id[f"f{n}"]["level"] == "error"]
    assert accepted == [0, 1, 2, 3, 4]
    assert refused == list(range(5, 20))
    assert all("rate limit" in by_id[f"f{n}"]["msg"] for n in refused)
    assert len(await _stored(world)) == 5
    await student.close()


async def test_statuses_stay_silent_for_clients_that_did_not_ask(world: World) -> None:
    """roslibpy does not understand status frames: without set_level, none is sent."""
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "teleport", "id": "quiet"})
    await student.send({"op": "subscribe", "id": "s", "topic": "/marsyard/link"})
    first = await student.recv()
    assert first["op"] == "publish" and first["topic"] == "/marsyard/link"
    await student.close()
