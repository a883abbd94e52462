"""A flood closes every connection of its sender, not only the socket that flooded: one
person's ten sockets do not each spend a budget of refusals before they are closed."""

from __future__ import annotations

import asyncio
from typing import Any

import pytest
import websockets

from tests.server.link.conftest import Peer, World

TWIST = {"linear": {"x": 0.1, "y": 0, "z": 0}, "angular": {"x": 0, "y": 0, "z": 0}}


async def _flood_until_closed(peer: Peer) -> int:
    frame = {"op": "publish", "topic": "/cmd_vel", "msg": TWIST}
    with pytest.raises(websockets.ConnectionClosed) as closed:
        for _ in range(5000):
            await peer.send(frame)
            await asyncio.sleep(0)
        await peer.recv()
    assert closed.value.rcvd is not None
    return closed.value.rcvd.code


async def test_a_person_s_flood_closes_their_other_sockets(world_factory: Any) -> None:
    world: World = await world_factory(
        settings_overrides={"link_viewer_frames_per_s": 1.0, "link_viewer_frame_burst": 10.0}
    )
    flooding = await Peer.connect(world.run_url(world.student))
    quiet = await Peer.connect(world.run_url(world.student))
    other = await Peer.connect(world.run_url(world.teacher))  # someone else: stays
    assert await _flood_until_closed(flooding) == 1008
    with pytest.raises(websockets.ConnectionClosed) as closed:
        await quiet.recv(within=30)
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008
    assert "another connection of yours" in closed.value.rcvd.reason
    await other.send({"op": "set_level", "level": "info"})
    await other.send({"op": "subscribe", "id": "s", "topic": "/nowhere"})
    reply = await other.recv_until(lambda f: f.get("op") == "status" and f.get("id") == "s")
    assert reply["level"] == "error"  # answered: still open
    await other.close()


async def test_a_person_s_flood_leaves_the_run_s_rover_connected(world_factory: Any) -> None:
    world: World = await world_factory(
        settings_overrides={"link_viewer_frames_per_s": 1.0, "link_viewer_frame_burst": 10.0}
    )
    student = await Peer.connect(world.run_url(world.student))
    rover = await Peer.connect(world.rover_url())
    assert await _flood_until_closed(student) == 1008
    await rover.send({"op": "set_level", "level": "info"})
    await rover.send({"op": "subscribe", "id": "s", "topic": "/nowhere"})
    reply = await rover.recv_until(lambda f: f.get("op") == "status" and f.get("id") == "s")
    assert reply["level"] == "error"  # a person's flood leaves the run's rover alone
    await rover.close()
