"""A connection closed for flooding reads no more of its frames: its socket is closed at once,
not once its send task has noticed (a flooder's frames are buffered by the hundred, and each
one read is parsed by the websocket protocol), and its sender's other connections with it."""

from __future__ import annotations

import asyncio
from collections.abc import Callable
from typing import Any

from starlette.websockets import WebSocketState

from server.link import protocol as p
from server.link.connection import LinkConnection
from server.link.hub import Hub
from server.link.sockets import pump

FRAME = '{"op": "publish", "topic": "/cmd_vel", "msg": {}}'


class FloodingSocket:
    """A websocket whose client has sent far more frames than the server will take."""

    application_state = WebSocketState.CONNECTED

    def __init__(self, conn: LinkConnection) -> None:
        self.conn = conn
        self.read_after_kick = 0
        self.closed_with: tuple[int, str] | None = None

    async def receive(self) -> dict[str, Any]:
        if self.conn.kicked is not None:
            self.read_after_kick += 1
        await asyncio.sleep(0)
        return {"type": "websocket.receive", "text": FRAME}

    async def close(self, code: int, reason: str) -> None:
        self.closed_with = (code, reason)
        self.application_state = WebSocketState.DISCONNECTED


class IdleSocket(FloodingSocket):
    """Another tab of the same person: open, sending nothing."""

    async def receive(self) -> dict[str, Any]:
        await asyncio.Event().wait()
        raise AssertionError("never")


async def test_a_flooding_sender_s_sockets_are_closed_with_nothing_more_read(
    make_hub: Callable[..., Hub],
) -> None:
    hub = make_hub()

    async def send(_frame: str | bytes) -> None:
        return None

    class Viewer(LinkConnection):
        def __init__(self) -> None:
            super().__init__(hub, send, 64 * 1024)
            self.flood_keys.append("user:1")
            self.limit_frames(per_s=1e-9, burst=4)

        async def dispatch(self, op: p.Op) -> None:
            return None

    async def still_allowed() -> bool:
        return True

    flooder, other = Viewer(), Viewer()
    flooding, idle = FloodingSocket(flooder), IdleSocket(other)
    pumps = [
        pump(socket, conn, still_allowed=still_allowed, recheck_s=60.0)  # type: ignore[arg-type]
        for socket, conn in ((flooding, flooder), (idle, other))
    ]
    await asyncio.wait_for(asyncio.gather(*pumps), 10)
    assert flooder.kicked is not None and flooding.closed_with == flooder.kicked
    assert flooding.closed_with[0] == 1008
    assert flooding.read_after_kick == 0, "frames were read after the flood was judged"
    assert idle.closed_with is not None and idle.closed_with[0] == 1008
    assert "another connection of yours" in idle.closed_with[1]
