"""The link's websocket shell against a local websockets server: reconnect and buffer."""

from __future__ import annotations

import asyncio
import json
from typing import Any

import websockets

from rover_agent.link import Backoff, Inbound, LinkClient

TWIST = {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}


async def test_client_reconnects_and_sends_what_it_buffered_while_down() -> None:
    sessions: list[list[dict[str, Any]]] = []
    second_session = asyncio.Event()
    inbound: list[Inbound] = []

    async def handler(socket: websockets.ServerConnection) -> None:
        frames: list[dict[str, Any]] = []
        sessions.append(frames)
        assert socket.request is not None
        assert socket.request.headers["Authorization"] == "Bearer tok"
        if len(sessions) == 1:
            for _ in range(6):  # the hello: 3 advertise, 2 subscribe, then one publish
                frames.append(json.loads(await socket.recv()))
            await socket.close()  # the link goes down
            return
        await socket.send(
            json.dumps({"op": "publish", "id": "m1", "topic": "/cmd_vel", "msg": TWIST})
        )
        async for text in socket:
            frames.append(json.loads(text))
            if sum(f["op"] == "publish" for f in frames) == 3:
                second_session.set()

    async with websockets.serve(handler, "127.0.0.1", 0, compression=None) as server:
        port = server.sockets[0].getsockname()[1]
        client = LinkClient(
            f"ws://127.0.0.1:{port}/ws/rover", "tok", inbound.append, Backoff(first_s=0.05)
        )
        runner = asyncio.create_task(client.run())
        client.publish("/marsyard/events", {"n": 0}, durable=True)
        await asyncio.wait_for(client.connected.wait(), 5)
        # wait until the client itself has seen the drop (it has no "down" event to await)
        while client.connected.is_set():  # noqa: ASYNC110
            await asyncio.sleep(0.01)
        for n in (1, 2):  # published while down: buffered
            client.publish("/marsyard/events", {"n": n}, durable=True)
        client.publish("/odom", {"n": 3}, durable=False)
        await asyncio.wait_for(second_session.wait(), 10)
        await client.close()
        await asyncio.wait_for(runner, 5)

    first, second = sessions
    assert [f["op"] for f in first[:5]] == ["advertise"] * 3 + ["subscribe"] * 2
    assert first[5] == {"op": "publish", "topic": "/marsyard/events", "msg": {"n": 0}}
    assert [f["op"] for f in second[:5]] == ["advertise"] * 3 + ["subscribe"] * 2  # hello again
    assert [f["msg"]["n"] for f in second[5:]] == [1, 2, 3]
    assert [(i.topic, i.frame_id) for i in inbound] == [("/cmd_vel", "m1")]
