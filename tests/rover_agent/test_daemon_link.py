"""The link's websocket shell against a local websockets server: reconnect, buffer, resend.

The server here plays a rosbridge peer that acknowledges events as Mars Yard's does (a
`queued` status with the event's id), so the client's at-least-once resend with ids that the
server recognises can be watched frame by frame.
"""

from __future__ import annotations

import asyncio
import itertools
import json
import time
from typing import Any

import websockets

from rover_agent.link import Backoff, Inbound, LinkClient

TWIST = {"linear": {"x": 0.1, "y": 0.0, "z": 0.0}, "angular": {"x": 0.0, "y": 0.0, "z": 0.0}}
HELLO = 6  # set_level, 3 advertise, 2 subscribe


def queued(frame_id: str) -> str:
    return json.dumps({"op": "status", "level": "info", "msg": "queued", "id": frame_id})


async def test_client_reconnects_resends_unacknowledged_events_and_sends_the_buffer() -> None:
    sessions: list[list[dict[str, Any]]] = []
    second_session = asyncio.Event()
    inbound: list[Inbound] = []

    async def handler(socket: websockets.ServerConnection) -> None:
        frames: list[dict[str, Any]] = []
        sessions.append(frames)
        assert socket.request is not None
        assert socket.request.headers["Authorization"] == "Bearer tok"
        if len(sessions) == 1:
            for _ in range(HELLO + 2):  # the hello, then two events
                frames.append(json.loads(await socket.recv()))
            await socket.send(queued("ev-0"))  # the first is acknowledged, the second is not
            await asyncio.sleep(0.1)
            await socket.close()  # the link goes down
            return
        await socket.send(
            json.dumps({"op": "publish", "id": "m1", "topic": "/cmd_vel", "msg": TWIST})
        )
        async for text in socket:
            frame = json.loads(text)
            frames.append(frame)
            if frame.get("op") == "publish" and frame["topic"] == "/marsyard/events":
                await socket.send(queued(frame["id"]))
            if sum(f["op"] == "publish" for f in frames) == 3:
                second_session.set()

    async with websockets.serve(handler, "127.0.0.1", 0, compression=None) as server:
        port = server.sockets[0].getsockname()[1]
        client = LinkClient(
            f"ws://127.0.0.1:{port}/ws/rover", "tok", inbound.append, Backoff(first_s=0.05)
        )
        runner = asyncio.create_task(client.run())
        client.publish("/marsyard/events", {"n": 0}, "event", "ev-0")
        client.publish("/marsyard/events", {"n": 1}, "event", "ev-1")
        await asyncio.wait_for(client.connected.wait(), 30)
        while client.connected.is_set():  # noqa: ASYNC110 (no "down" event to await)
            await asyncio.sleep(0.01)
        client.publish("/marsyard/events", {"n": 2}, "event", "ev-2")  # while down: buffered
        client.publish("/odom", {"n": 3}, "telemetry")
        await asyncio.wait_for(second_session.wait(), 30)
        assert await client.flush(30)  # every event acknowledged
        await client.close()
        await asyncio.wait_for(runner, 30)

    first, second = sessions
    assert first[0] == {"op": "set_level", "level": "info"}
    assert [f["op"] for f in first[1:HELLO]] == ["advertise"] * 3 + ["subscribe"] * 2
    assert [f["id"] for f in first[HELLO:]] == ["ev-0", "ev-1"]
    assert [f["op"] for f in second[1:HELLO]] == ["advertise"] * 3 + ["subscribe"] * 2
    published = [f for f in second[HELLO:] if f["op"] == "publish"]
    # ev-1 was sent but never acknowledged: sent again, first, with the same id
    assert [(f.get("id"), f["msg"]["n"]) for f in published] == [
        ("ev-1", 1),
        ("ev-2", 2),
        (None, 3),
    ]
    assert [(i.topic, i.frame_id) for i in inbound] == [("/cmd_vel", "m1")]


async def test_a_refused_token_is_retried_slowly_not_in_a_loop() -> None:
    attempts: list[float] = []

    async def refuse(connection: Any, request: Any) -> Any:
        attempts.append(time.monotonic())
        return connection.respond(403, "bad token\n")

    async with websockets.serve(
        lambda s: s.close(), "127.0.0.1", 0, process_request=refuse
    ) as server:
        port = server.sockets[0].getsockname()[1]
        client = LinkClient(
            f"ws://127.0.0.1:{port}/ws/rover", "wrong", lambda _: None, Backoff(0.01, 0.5)
        )
        runner = asyncio.create_task(client.run())
        while len(attempts) < 3:  # noqa: ASYNC110 (the server's handler counts them)
            await asyncio.sleep(0.05)
        assert client.state == "refused" and "403" in client.last_error
        await client.close()
        await asyncio.wait_for(runner, 30)
    # at the longest backoff (0.5 s), not every 10 ms: a loaded machine only spaces them more
    gaps = [later - earlier for earlier, later in itertools.pairwise(attempts)]
    assert all(gap >= 0.5 * 0.9 for gap in gaps), gaps
