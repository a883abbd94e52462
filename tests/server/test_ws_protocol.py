"""A websocket's reads are parsed a slice a turn, at the pace the app takes the frames, and a
client still sending long after the server's close is cut off.

The protocol runs with a transport that records what uvicorn does to it (no socket): the
client's bytes are fed as one read of the event loop would bring them.
"""

from __future__ import annotations

import asyncio
from typing import Any

import pytest
import uvicorn
from uvicorn.server import ServerState
from websockets.client import ClientProtocol
from websockets.frames import Close
from websockets.uri import parse_uri

from server.core.ws_protocol import (
    CLOSE_REPLY_WITHIN_BYTES,
    SLICE_BYTES,
    SlicedWebSocketProtocol,
)

FRAME = b'{"op":"publish","topic":"/marsyard/events","msg":{"kind":"log","text":"x"}}'


class Transport(asyncio.Transport):
    def __init__(self) -> None:
        super().__init__()
        self.written = bytearray()
        self.reading = True
        self.closed = False

    def write(self, data: Any) -> None:
        self.written += data

    def pause_reading(self) -> None:
        self.reading = False

    def resume_reading(self) -> None:
        self.reading = True

    def is_closing(self) -> bool:
        return self.closed

    def close(self) -> None:
        self.closed = True

    def get_extra_info(self, name: str, default: Any = None) -> Any:
        return ("127.0.0.1", 8000) if name in ("sockname", "peername") else default


class App:
    """Accepts, then hands each received message to the test (`taken`) when told to take."""

    def __init__(self) -> None:
        self.taken: list[dict[str, Any]] = []
        self.take = asyncio.Event()
        self.close = False

    async def __call__(self, scope: Any, receive: Any, send: Any) -> None:
        assert (await receive())["type"] == "websocket.connect"
        await send({"type": "websocket.accept"})
        while True:
            await self.take.wait()
            if self.close:
                await send({"type": "websocket.close", "code": 1008, "reason": "flooding"})
                return
            message = await receive()
            if message["type"] == "websocket.disconnect":
                return
            self.taken.append(message)


async def turns(n: int = 20) -> None:
    for _ in range(n):
        await asyncio.sleep(0)


async def opened(app: App) -> tuple[SlicedWebSocketProtocol, Transport, ClientProtocol]:
    config = uvicorn.Config(app, ws_per_message_deflate=False, log_level="warning")
    config.load()
    protocol = SlicedWebSocketProtocol(config, ServerState(), {})
    transport = Transport()
    protocol.connection_made(transport)
    client = ClientProtocol(parse_uri("ws://127.0.0.1:8000/ws"))
    client.send_request(client.connect())
    protocol.data_received(b"".join(client.data_to_send()))
    await turns()
    client.receive_data(bytes(transport.written))
    assert client.events_received(), "the handshake was not answered"
    return protocol, transport, client


def frames(client: ClientProtocol, count: int, data: bytes = FRAME) -> bytes:
    for _ in range(count):
        client.send_text(data)
    return b"".join(client.data_to_send())


async def test_a_read_of_many_frames_is_parsed_as_the_app_takes_them() -> None:
    app = App()
    protocol, transport, client = await opened(app)
    read = frames(client, 3000)  # 240 KB: one read of uvloop's
    assert len(read) > 10 * SLICE_BYTES

    protocol.data_received(read)

    # one slice parsed, the rest held and the socket not read
    assert protocol.queue.qsize() <= SLICE_BYTES // len(FRAME) + 1
    assert not transport.reading
    await turns()
    assert protocol.queue.qsize() <= SLICE_BYTES // len(FRAME) + 1, "parsed before taken"
    app.take.set()
    for _ in range(200):
        await asyncio.sleep(0)
        if len(app.taken) == 3000:
            break
    assert [m["text"] for m in app.taken] == [FRAME.decode()] * 3000
    assert transport.reading, "the socket is read again once all is parsed and taken"


async def test_a_large_frame_is_put_together_without_the_app_taking_anything() -> None:
    app = App()
    protocol, transport, client = await opened(app)
    picture = b"p" * (6 * SLICE_BYTES)

    protocol.data_received(frames(client, 1, picture) + frames(client, 1))
    await turns()

    assert protocol.queue.qsize() == 2
    app.take.set()
    await turns()
    assert [m["bytes" if "bytes" in m else "text"] for m in app.taken] == [
        picture.decode(),
        FRAME.decode(),
    ]
    assert transport.reading


@pytest.mark.parametrize("flooding", [False, True])
async def test_after_the_servers_close_only_a_little_is_read_for_the_reply(
    flooding: bool,
) -> None:
    app = App()
    protocol, transport, client = await opened(app)
    app.close = True
    app.take.set()
    await turns()
    assert protocol.close_sent

    if flooding:  # what the client had sent before it saw the close
        buffered = frames(client, 2 * CLOSE_REPLY_WITHIN_BYTES // len(FRAME))
        for at in range(0, len(buffered), 65536):
            protocol.data_received(buffered[at : at + 65536])
            await turns()
        assert transport.closed, "a client still sending past the reply's allowance is cut off"
        return
    in_flight = frames(client, 10)  # on its way when the close reached the client
    client.send_close(1008, "flooding")
    protocol.data_received(in_flight + b"".join(client.data_to_send()))
    await turns()
    assert isinstance(protocol.conn.close_rcvd, Close), "the close reply was read"
    assert transport.closed
