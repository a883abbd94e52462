"""A line delivers in its order whatever the topic, across a restart too."""

from __future__ import annotations

import asyncio
from typing import Any

import httpx

from tests.server.link.conftest import Peer, ThreadServer, World, link_app

TWIST = {"linear": {"x": 0.1, "y": 0, "z": 0}, "angular": {"x": 0, "y": 0, "z": 0}}


async def _send_script(world: World) -> str:
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        reply = await http.post(
            f"/api/runs/{world.run_id}/script",
            json={"text": "forward 1\n"},
            headers=world.student.headers,
        )
    assert reply.status_code == 202, reply.text
    message_id: str = reply.json()["message_id"]
    return message_id


async def _send_twist(world: World, frame_id: str) -> str:
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "info"})
    await student.send({"op": "publish", "id": frame_id, "topic": "/cmd_vel", "msg": TWIST})
    ack = await student.recv_until(lambda f: f.get("id") == frame_id)
    await student.close()
    message_id: str = ack["message_id"]
    return message_id


async def _received_in_order(world: World, count: int) -> list[str]:
    rover = await Peer.connect(world.rover_url())
    # the topic sent second is subscribed first, as a reconnecting daemon may
    await rover.send({"op": "subscribe", "topic": "/cmd_vel"})
    await asyncio.sleep(0.2)
    await rover.send({"op": "subscribe", "topic": "/marsyard/script"})
    got = [(await rover.recv(within=5))["id"] for _ in range(count)]
    await rover.close()
    return got


async def test_commands_reach_a_returning_rover_in_the_order_sent(world_factory: Any) -> None:
    world: World = await world_factory(uplink_delay_s=0.0)
    sent = [
        await _send_script(world),
        await _send_twist(world, "t1"),
        await _send_script(world),
        await _send_twist(world, "t2"),
    ]
    assert await _received_in_order(world, 4) == sent


async def test_order_across_topics_holds_after_a_restart(world_factory: Any) -> None:
    world: World = await world_factory(uplink_delay_s=0.0)
    sent = [await _send_script(world), await _send_twist(world, "t1")]
    world.extra["server"].stop()
    server = ThreadServer(link_app(world.settings))
    world.port = await asyncio.to_thread(server.start)
    try:
        assert await _received_in_order(world, 2) == sent
    finally:
        server.stop()
