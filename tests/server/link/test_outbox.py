"""The slow-client policy of one connection's outbox, with a socket that we stall at will."""

from __future__ import annotations

import asyncio

from server.link.bus import InProcessBus
from server.link.outbox import Outbox


class StallableSocket:
    def __init__(self) -> None:
        self.sent: list[str] = []
        self.open = asyncio.Event()
        self.open.set()

    async def send(self, frame: str) -> None:
        await self.open.wait()
        self.sent.append(frame)


async def _drain(outbox: Outbox) -> None:
    for _ in range(100):
        if not len(outbox):
            return
        await asyncio.sleep(0.01)


async def test_stalled_client_keeps_every_command_and_only_the_newest_pictures() -> None:
    socket = StallableSocket()
    outbox = Outbox(socket.send, reliable_max=1000, thin_max=2)
    runner = asyncio.create_task(outbox.run())
    socket.open.clear()  # the client stops reading
    outbox.put("first-frame", "/camera/a")
    await asyncio.sleep(0.01)  # the sender is now blocked on it
    for n in range(50):
        outbox.put(f"frame-{n}", "/camera/a")
        if n % 10 == 0:
            outbox.put(f"event-{n}")
    assert len(outbox) <= 2 + 5 + 50  # bounded by the thin limit, not by the stream
    socket.open.set()
    await _drain(outbox)
    outbox.close()
    await runner
    events = [f for f in socket.sent if f.startswith("event")]
    frames = [f for f in socket.sent if f.startswith("frame")]
    assert events == [f"event-{n}" for n in range(0, 50, 10)]  # all, in order
    assert frames == ["frame-48", "frame-49"]  # newest win
    assert outbox.thinned == 48


async def test_a_healthy_client_gets_every_frame_in_order() -> None:
    socket = StallableSocket()
    outbox = Outbox(socket.send, thin_max=2)
    runner = asyncio.create_task(outbox.run())
    for n in range(200):
        outbox.put(f"frame-{n}", "/odom")
        await asyncio.sleep(0)
    await _drain(outbox)
    outbox.close()
    await runner
    assert socket.sent == [f"frame-{n}" for n in range(200)]


async def test_too_many_reliable_frames_close_the_connection() -> None:
    socket = StallableSocket()
    socket.open.clear()
    outbox = Outbox(socket.send, reliable_max=10)
    runner = asyncio.create_task(outbox.run())
    for n in range(12):
        outbox.put(f"event-{n}")
    await asyncio.wait_for(runner, 30)
    assert outbox.overflowed and outbox.closed


async def test_bus_delivers_to_receivers_and_unsubscribes() -> None:
    bus = InProcessBus()
    got: list[tuple[str, bool]] = []
    unsubscribe = bus.subscribe("run:1:/odom", lambda frame, thin: got.append((frame, thin)))
    bus.publish("run:1:/odom", "a", True)
    bus.publish("run:2:/odom", "b")
    confirmed: list[bool] = []
    bus.deliver("run:1:/odom", "d", confirmed.append)  # the receiver took it
    unsubscribe()
    bus.publish("run:1:/odom", "c")
    bus.deliver("run:1:/odom", "e", confirmed.append)  # nobody did
    assert got == [("a", True), ("d", False)]
    assert confirmed == [True, False]
