"""A due time the line cannot keep is a clear refusal, and it leaves the line as it was."""

from __future__ import annotations

from typing import Any

import httpx
import pytest

from server.link.delayline import DelayLine, LineSpec
from server.link.errors import LineSaturated
from tests.server.link.conftest import Peer, World

RUN_START = 1_800_000_000.0


def test_a_saturated_line_refuses_and_does_not_move() -> None:
    line = DelayLine(LineSpec(delay_s=1.0, bandwidth_bps=100.0), RUN_START)
    taken = 0
    with pytest.raises(LineSaturated):
        while taken < 1000:  # 8 MiB pictures, about 7.8 days each on the wire
            line.send(RUN_START, size_bytes=8 * 1024 * 1024)
            taken += 1
    assert 40 < taken < 60
    before = (line.free_at, line.last_due)
    with pytest.raises(LineSaturated):
        line.send(RUN_START, size_bytes=8 * 1024 * 1024)
    assert (line.free_at, line.last_due) == before


async def test_a_mission_stored_with_a_tiny_bandwidth_refuses_clearly(world_factory: Any) -> None:
    # a mission stored before the limit existed: the server must still answer, not fail
    world: World = await world_factory(uplink_bandwidth_bps=1e-9)
    student = await Peer.connect(world.run_url(world.student))
    await student.send({"op": "set_level", "level": "error"})
    for n in range(2):  # the first refusal does not break the next send
        await student.send(
            {
                "op": "publish",
                "id": f"c{n}",
                "topic": "/cmd_vel",
                "msg": {"linear": {"x": 0.1, "y": 0, "z": 0}, "angular": {"x": 0, "y": 0, "z": 0}},
            }
        )
        status = await student.recv_until(lambda f: f.get("op") == "status")
        assert status["id"] == f"c{n}" and "saturated" in status["msg"]
    async with httpx.AsyncClient(base_url=world.http, timeout=60) as http:
        reply = await http.post(
            f"/api/runs/{world.run_id}/script",
            json={"text": "forward 1\n"},
            headers=world.student.headers,
        )
        assert reply.status_code == 429 and "saturated" in reply.json()["detail"]
        listed = await http.get(f"/api/runs/{world.run_id}/messages", headers=world.student.headers)
        assert listed.status_code == 200 and listed.json()["total"] == 0
    await student.close()
