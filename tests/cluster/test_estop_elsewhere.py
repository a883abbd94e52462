"""A teacher's emergency stop sent through a process that does not own the run's lines (two
servers on one PostgreSQL and one Redis): it reaches the rover at once, past the delay, and
is stored as a bypass row of the run's uplink, as on the owner, and the reply names it."""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Any

import httpx

from tests.server.link.conftest import Peer
from tests.waiting import eventually

UPLINK_S = 60.0


async def test_a_stop_through_a_process_that_does_not_own_the_run_is_stored(
    two_processes: Callable[..., Any],
) -> None:
    async with two_processes(uplink_delay_s=UPLINK_S) as (world, ports, hubs):
        owner = await eventually(
            lambda: next((n + 1 for n, hub in enumerate(hubs) if hub.owns(world.run_id)), 0),
            within_s=30,
            what="a process owns the run's lines",
        )
        other = 2 - owner  # the index of the process that does not own them
        base = f"http://127.0.0.1:{ports[other]}"
        rover = await Peer.connect(
            f"ws://127.0.0.1:{ports[other]}/ws/rover?token={world.rover_token}"
        )
        try:
            await rover.send({"op": "subscribe", "topic": "/cmd_vel"})
            async with httpx.AsyncClient(
                base_url=base, headers=world.teacher.headers, timeout=60
            ) as http:
                started = time.monotonic()
                stop = await http.post(f"/api/runs/{world.run_id}/stop", json={"reason": "wall"})
                assert stop.status_code == 202, stop.text
                got = await rover.recv_until(lambda f: f.get("topic") == "/marsyard/estop")
                assert time.monotonic() - started < UPLINK_S / 2  # not through the delay
                assert got["msg"]["reason"] == "wall"

                async def stored() -> list[dict[str, Any]] | None:
                    reply = await http.get(f"/api/runs/{world.run_id}/messages")
                    assert reply.status_code == 200, reply.text
                    rows = [row for row in reply.json()["items"] if row["bypass"]]
                    return rows if rows and rows[0]["status"] != "queued" else None

                rows = await eventually(stored, within_s=30, what="the stop is stored as a row")
            assert len(rows) == 1 and rows[0]["status"] == "delivered"
            assert rows[0]["topic"] == "/marsyard/estop"
            assert rows[0]["message_id"] == got["id"]
            # the reply through the other process names the message the owner stored
            assert stop.json()["message_id"] == got["id"]
            assert stop.json()["seq"] == rows[0]["seq"]
        finally:
            await rover.close()
