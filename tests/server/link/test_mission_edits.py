"""A mission's delays edited while its run is on: the change event reaches the run's lines.

What is already on a line keeps its due time; what is sent after the edit is planned with the
new delay, and never overtakes what was sent before it (a line is first in, first out)."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import httpx
import pytest

from tests.server.link.conftest import Peer, World

pytestmark = pytest.mark.backends

TWIST = {"linear": {"x": 0.2, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
LONG_S = 60.0  # the new delay: nothing sent after the edit arrives during the test


async def edit_uplink(world: World, delay_s: float, viewer: Peer) -> None:
    """The teacher sets the mission's uplink delay; returns once the viewer's LinkState says
    so (the run's lines have it)."""
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        edited = await http.patch(
            f"/api/missions/{world.mission_id}",
            json={"uplink_delay_s": delay_s},
            headers=world.teacher.headers,
        )
        assert edited.status_code == 200, edited.text
    await viewer.recv_until(
        lambda f: f.get("topic") == "/marsyard/link" and f["msg"]["uplink"]["delay_s"] == delay_s
    )


async def publish(student: Peer, frame_id: str) -> tuple[float, dict[str, Any]]:
    sent = time.time()
    await student.send({"op": "publish", "id": frame_id, "topic": "/cmd_vel", "msg": TWIST})
    ack = await student.recv_until(lambda f: f.get("id") == frame_id)
    assert ack["msg"] == "queued", ack
    return sent, ack


async def test_an_edited_delay_reaches_the_running_lines(
    world_factory: Callable[..., Any],
) -> None:
    world: World = await world_factory(uplink_delay_s=1.0)
    rover = await Peer.connect(world.rover_url())
    student = await Peer.connect(world.run_url(world.student))
    try:
        await rover.send({"op": "subscribe", "id": "s", "topic": "/cmd_vel"})
        await student.send({"op": "set_level", "level": "info"})
        await student.send({"op": "advertise", "id": "a", "topic": "/cmd_vel"})
        await student.send({"op": "subscribe", "id": "l", "topic": "/marsyard/link"})
        _, before = await publish(student, "before")

        await edit_uplink(world, LONG_S, student)
        sent, after = await publish(student, "after")
        # planned with the new delay
        assert after["due"] >= sent + LONG_S - 0.05
        # the command sent before the edit kept its due time, and arrives
        got = await rover.recv_until(lambda f: f.get("topic") == "/cmd_vel")
        assert got["id"] == before["message_id"]
        assert time.time() >= before["due"] - 0.01

        # shortened again: the next command is planned with the short delay, but a line is
        # first in, first out: it is not due before the one still on its way
        await edit_uplink(world, 0.5, student)
        sent, last = await publish(student, "last")
        assert last["due"] >= after["due"]
        async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
            listed = await http.get(
                f"/api/runs/{world.run_id}/messages", headers=world.teacher.headers
            )
            assert listed.status_code == 200, listed.text
        queued = {row["message_id"] for row in listed.json()["items"] if row["status"] == "queued"}
        assert {after["message_id"], last["message_id"]} <= queued
    finally:
        await student.close()
        await rover.close()
