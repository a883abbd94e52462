"""A rover's event whose acknowledgement was lost is sent again under the same id, and the
rover reconnected to another process meanwhile (two servers on one PostgreSQL and one
Redis): the process that owns the run's lines stored it once, so the viewers see it once."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

from tests.server.link.conftest import Peer
from tests.waiting import eventually

EVENTS = "/marsyard/events"


async def test_an_event_resent_through_another_process_reaches_viewers_once(
    two_processes: Callable[..., Any],
) -> None:
    async with two_processes(downlink_delay_s=0.5) as (world, ports, hubs):
        await eventually(
            lambda: any(hub.owns(world.run_id) for hub in hubs),
            within_s=30,
            what="a process owns the run's lines",
        )
        rover_urls = [f"ws://127.0.0.1:{port}/ws/rover?token={world.rover_token}" for port in ports]
        viewer = await Peer.connect(
            f"ws://127.0.0.1:{ports[0]}/ws/runs/{world.run_id}?token={world.teacher.token}"
        )
        try:
            await viewer.send({"op": "subscribe", "id": "e", "topic": EVENTS})
            event = {"op": "publish", "id": "ev-1", "topic": EVENTS, "msg": {"kind": "found"}}
            # the event through each process in turn: the second is the resend after a
            # reconnect (the first acknowledgement counts as lost)
            for url in rover_urls:
                rover = await Peer.connect(url)
                try:
                    await rover.send({"op": "set_level", "level": "info"})
                    await rover.send(event)
                    ack = await rover.recv_until(lambda f: f.get("id") == "ev-1")
                    assert ack["op"] == "status" and ack["msg"] == "queued", ack
                finally:
                    await rover.close()
            rover = await Peer.connect(rover_urls[1])
            try:
                await rover.send({"op": "set_level", "level": "info"})
                last = {"op": "publish", "id": "ev-2", "topic": EVENTS, "msg": {"kind": "done"}}
                await rover.send(last)
                await rover.recv_until(lambda f: f.get("id") == "ev-2")
            finally:
                await rover.close()
            kinds: list[str] = []
            while "done" not in kinds:
                frame = await viewer.recv_until(lambda f: f.get("topic") == EVENTS)
                kinds.append(frame["msg"]["kind"])
            assert kinds == ["found", "done"]
        finally:
            await viewer.close()
