"""Commands up and telemetry down through a run's 2 s delay lines, with raw rosbridge frames."""

from __future__ import annotations

import time
from typing import Any

import httpx
import pytest

from tests.server.link.conftest import Peer, World
from tests.waiting import eventually

# runs on PostgreSQL and the Redis bus too: `pytest --backend=postgres-redis`
pytestmark = pytest.mark.backends

TWIST = {"linear": {"x": 0.2, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.1}}


async def test_command_crosses_the_uplink_after_its_delay(world: World) -> None:
    rover = await Peer.connect(world.rover_url())
    await rover.send(
        {"op": "subscribe", "id": "s", "topic": "/cmd_vel", "type": "geometry_msgs/Twist"}
    )
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    await student.send(
        {"op": "advertise", "id": "a1", "topic": "/cmd_vel", "type": "geometry_msgs/Twist"}
    )
    sent = time.time()
    await student.send({"op": "publish", "id": "p1", "topic": "/cmd_vel", "msg": TWIST})
    ack = await student.recv_until(lambda f: f.get("id") == "p1")
    acked = time.time()
    assert ack["op"] == "status" and ack["level"] == "info" and ack["msg"] == "queued"
    # due 2 s after the server had it: after it was sent, before it was acknowledged
    assert sent + 2.0 - 0.01 <= ack["due"] <= acked + 2.0 + 0.01
    got = await rover.recv()
    arrived = time.time()
    assert got["op"] == "publish" and got["topic"] == "/cmd_vel" and got["msg"] == TWIST
    assert got["id"] == ack["message_id"]
    assert arrived >= ack["due"] - 0.01
    assert arrived - sent >= 2.0 - 0.05
    await rover.close()
    await student.close()


async def test_telemetry_reaches_every_viewer_after_the_downlink_delay(world: World) -> None:
    viewers = [
        await Peer.connect(world.run_url(person))
        for person in (world.student, world.teacher, world.observer)
    ]
    for viewer in viewers:
        await viewer.send({"op": "subscribe", "id": "o", "topic": "/odom"})
        # a socket's frames are handled in order: once a later call is answered, the
        # subscription is in place (a fixed pause was too short on a loaded machine)
        await viewer.send({"op": "call_service", "id": "ready", "service": "/rosapi/topics"})
        await viewer.recv_until(lambda f: f.get("id") == "ready")
    rover = await Peer.connect(world.rover_url())
    sent = time.time()
    await rover.send({"op": "publish", "topic": "/odom", "msg": {"seq": 1}})
    for viewer in viewers:
        got = await viewer.recv()
        assert got["topic"] == "/odom" and got["msg"] == {"seq": 1}
        assert time.time() - sent >= 2.0 - 0.02
    for peer in [*viewers, rover]:
        await peer.close()


async def test_messages_lists_times_and_status(world: World) -> None:
    rover = await Peer.connect(world.rover_url())
    await rover.send({"op": "subscribe", "topic": "/cmd_vel"})
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    await student.send({"op": "publish", "id": "p1", "topic": "/cmd_vel", "msg": TWIST})
    await student.recv_until(lambda f: f.get("id") == "p1")
    await rover.recv()
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:

        async def delivery_written() -> dict[str, Any] | None:
            url = f"/api/runs/{world.run_id}/messages"
            reply = await http.get(url, headers=world.student.headers)
            assert reply.status_code == 200, reply.text
            body: dict[str, Any] = reply.json()
            return body if body["items"] and body["items"][0]["status"] != "queued" else None

        body = await eventually(delivery_written, what="the delivery is written")
        assert body["total"] == 1
        row = body["items"][0]
        assert row["status"] == "delivered" and row["topic"] == "/cmd_vel"
        assert row["client_id"] == "p1" and not row["late"] and not row["expired"]
        assert row["sent_at"] <= row["departed_at"] < row["due_at"] <= row["delivered_at"]
        hidden = await http.get(
            f"/api/runs/{world.other_run_id}/messages", headers=world.student.headers
        )
        assert hidden.status_code == 404
    await rover.close()
    await student.close()


async def test_rosapi_questions_are_answered_at_once(world: World) -> None:
    """What roslibpy's Ros.get_topics() and get_time() ask a rosbridge server."""
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "call_service", "id": "t", "service": "/rosapi/topics", "args": {}})
    reply = await student.recv()
    assert reply["id"] == "t" and reply["result"] is True
    # no rover has connected: only the server's own topics, real names (no patterns)
    assert reply["values"]["topics"] == ["/marsyard/link", "/rosout"]
    asked = time.time()
    await student.send({"op": "call_service", "id": "g", "service": "/rosapi/get_time"})
    reply = await student.recv()
    assert int(asked) <= reply["values"]["time"]["secs"] <= time.time()  # the server's clock
    await student.close()
