"""A mission's delay edited through one process reaches the lines of its run on the process
that owns them (two servers on one PostgreSQL and one Redis): a command sent afterwards,
through either process, is planned with the new delay; the one already on its way keeps its
due time."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import httpx

from server.link.topics import Direction
from tests.server.link.conftest import Peer
from tests.waiting import eventually

TWIST = {"linear": {"x": 0.2, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
NEW_DELAY_S = 60.0


async def test_an_edit_through_another_process_reaches_the_owners_lines(
    two_processes: Callable[..., Any],
) -> None:
    async with two_processes(uplink_delay_s=1.0) as (world, ports, hubs):
        owner = await eventually(
            lambda: next((n + 1 for n, hub in enumerate(hubs) if hub.owns(world.run_id)), 0),
            within_s=30,
            what="a process owns the run's lines",
        )
        other = 2 - owner  # the index of the process that does not own them
        line = hubs[owner - 1].scheduler.lines[(world.run_id, Direction.up)]
        student = await Peer.connect(
            f"ws://127.0.0.1:{ports[other]}/ws/runs/{world.run_id}?token={world.student.token}"
        )
        try:
            await student.send({"op": "set_level", "level": "info"})
            await student.send({"op": "advertise", "id": "a", "topic": "/cmd_vel"})

            async def publish(frame_id: str) -> tuple[float, dict[str, Any]]:
                sent = time.time()
                await student.send(
                    {"op": "publish", "id": frame_id, "topic": "/cmd_vel", "msg": TWIST}
                )
                ack = await student.recv_until(lambda f: f.get("id") == frame_id)
                assert ack["msg"] == "queued", ack
                return sent, ack

            sent, before = await publish("before")
            assert before["due"] < sent + NEW_DELAY_S / 2
            async with httpx.AsyncClient(
                base_url=f"http://127.0.0.1:{ports[other]}", timeout=60
            ) as http:
                edited = await http.patch(
                    f"/api/missions/{world.mission_id}",
                    json={"uplink_delay_s": NEW_DELAY_S},
                    headers=world.teacher.headers,
                )
                assert edited.status_code == 200, edited.text
            await eventually(
                lambda: line.delay.spec.delay_s == NEW_DELAY_S,
                what="the owner's uplink has the new delay",
            )
            sent, after = await publish("after")
            assert after["due"] >= sent + NEW_DELAY_S - 0.05
            assert after["message_id"] != before["message_id"]
        finally:
            await student.close()
