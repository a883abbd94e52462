"""A rover-service reply is taken only from the rover the call went to, by an unguessable id."""

from __future__ import annotations

import asyncio
from typing import Any

from sqlalchemy import update

from server.core.database import Database
from server.core.security import new_token, token_digest
from server.rovers.models import Rover
from tests.server.link.conftest import Peer, World


async def second_rover_url(world: World) -> str:
    token = new_token()
    db = Database(world.settings.resolved_database_url)
    try:
        async with db.transaction() as session:
            await session.execute(
                update(Rover)
                .where(Rover.name == "link-rover-2")
                .values(token_hash=token_digest(token))
            )
    finally:
        await db.dispose()
    return world.ws(f"/ws/rover?token={token}")


async def test_another_rover_cannot_answer_a_call(world_factory: Any) -> None:
    world: World = await world_factory(uplink_delay_s=0.0, downlink_delay_s=0.0)
    rover = await Peer.connect(world.rover_url())
    intruder = await Peer.connect(await second_rover_url(world))
    await intruder.send({"op": "set_level", "level": "error"})
    await rover.send({"op": "advertise_service", "service": "/battery", "type": "std_srvs/Trigger"})
    await asyncio.sleep(0.2)
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "call_service", "id": "b1", "service": "/battery", "args": {}})
    call = await rover.recv_until(lambda f: f.get("op") == "call_service")
    call_id = call["id"]
    assert call_id != f"r{world.run_id}u1" and len(call_id) > 20  # nothing to guess from
    for forged_id in (call_id, f"r{world.run_id}u1"):
        await intruder.send(
            {
                "op": "service_response",
                "id": forged_id,
                "service": "/battery",
                "values": {"battery": 0.01},
                "result": True,
            }
        )
    refused = await intruder.recv_until(lambda f: f.get("op") == "status")
    assert "no call with this id" in refused["msg"]
    await rover.send(
        {
            "op": "service_response",
            "id": call_id,
            "service": "/battery",
            "values": {"battery": 0.93},
            "result": True,
        }
    )
    reply = await student.recv_until(lambda f: f.get("op") == "service_response")
    assert reply["id"] == "b1" and reply["values"] == {"battery": 0.93}
    for peer in (student, rover, intruder):
        await peer.close()
