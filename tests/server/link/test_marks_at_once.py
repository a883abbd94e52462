"""A delivered script is marked delivered in a commit of its own, at once: were its mark to
wait for the next command's commit (as a /cmd_vel's does), a kill -9 meanwhile would send it
again after the restart, and a stock rosbridge client, which does not de-dupe ids, would run
it twice."""

from __future__ import annotations

from typing import Any

import httpx

from tests.server.link.conftest import Peer, World, stored_messages
from tests.server.link.test_hub_changes import hub_of
from tests.waiting import eventually


async def test_a_delivered_script_is_marked_without_waiting_for_another_write(
    world_factory: Any,
) -> None:
    world: World = await world_factory(uplink_delay_s=0.0, downlink_delay_s=0.0)
    # nothing waits out: a mark that may wait goes only with another write's commit
    hub_of(world).writer.marks_wait_s = 600.0
    rover = await Peer.connect(world.rover_url())
    await rover.send({"op": "subscribe", "topic": "/marsyard/script"})
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        queued = await http.post(
            f"/api/runs/{world.run_id}/script",
            json={"text": "forward 0.5\n"},
            headers=world.student.headers,
        )
    assert queued.status_code == 202, queued.text
    message_id = queued.json()["message_id"]
    got = await rover.recv_until(lambda f: f.get("topic") == "/marsyard/script")
    assert got["id"] == message_id

    async def script_status() -> str | None:
        for message in await stored_messages(world):
            if message["topic"] == "/marsyard/script":
                status: str = message["status"]
                return status
        return None

    async def marked() -> bool:
        return await script_status() == "delivered"

    await eventually(marked, what="the script's delivery is committed")
    await rover.close()
