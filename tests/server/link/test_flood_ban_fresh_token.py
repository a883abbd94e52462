"""A person kept out for flooding who connects again with a fresh token (which the
credential's own ban does not know) is refused as soon as that token names them: before the
run is read or set up, whatever run they ask for."""

from __future__ import annotations

import asyncio
from typing import Any

import httpx
import pytest
import websockets

from tests.server.link.conftest import Peer, World
from tests.server.link.test_write_path import statements

TWIST = {"linear": {"x": 0.1, "y": 0, "z": 0}, "angular": {"x": 0, "y": 0, "z": 0}}


async def test_a_banned_person_s_fresh_token_is_refused_before_the_run_is_read(
    world_factory: Any,
) -> None:
    world: World = await world_factory(
        settings_overrides={"link_viewer_frames_per_s": 1.0, "link_viewer_frame_burst": 10.0}
    )
    flooding = await Peer.connect(world.run_url(world.student))
    with pytest.raises(websockets.ConnectionClosed) as closed:
        for _ in range(5000):
            await flooding.send({"op": "publish", "topic": "/cmd_vel", "msg": TWIST})
            await asyncio.sleep(0)
        await flooding.recv()
    assert closed.value.rcvd is not None and closed.value.rcvd.code == 1008

    async with httpx.AsyncClient(base_url=world.http, timeout=30) as http:
        login = await http.post(
            "/api/auth/token",
            data={"username": world.student.username, "password": world.student.password},
        )
    assert login.status_code == 200, login.text
    fresh = login.json()["access_token"]
    assert fresh != world.student.token

    # a run that does not exist: were it read first, the answer would be "not found" (403)
    url = world.ws(f"/ws/runs/{world.run_id + 1000}?token={fresh}")
    with statements(world) as seen:
        again = await Peer.connect(url)
        with pytest.raises(websockets.ConnectionClosed) as refused:
            await again.recv()
    assert refused.value.rcvd is not None and refused.value.rcvd.code == 1008
    assert refused.value.rcvd.reason.startswith("flooding: connect again in")
    # the token's one query, and nothing about runs or missions
    assert not [s for s in seen if " runs" in s or " missions" in s], seen
