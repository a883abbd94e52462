"""A stalled viewer holds its byte budget, not the stream it stopped reading."""

from __future__ import annotations

import asyncio
import tracemalloc

from server.link.outbox import Outbox

FRAME_CHARS = 100_000


class StalledSocket:
    def __init__(self) -> None:
        self.sent: list[str] = []
        self.open = asyncio.Event()

    async def send(self, frame: str) -> None:
        await self.open.wait()
        self.sent.append(frame)


def picture(n: int) -> str:
    return f"{n:08d}" + "x" * FRAME_CHARS  # a new string each time, as the rover's frames are


async def test_thinned_frames_are_released_at_once() -> None:
    socket = StalledSocket()
    outbox = Outbox(socket.send, thin_max=16)
    runner = asyncio.create_task(outbox.run())
    outbox.put(picture(-1), "/camera/front")
    await asyncio.sleep(0.01)  # the writer is stuck on the first frame
    tracemalloc.start()
    try:
        for n in range(2_000):  # 200 MB of pictures to a viewer that reads none
            outbox.put(picture(n), "/camera/front")
        held, _peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert held < 20 * FRAME_CHARS + 1_000_000  # 16 alive and some bookkeeping
    assert len(outbox) <= 16
    socket.open.set()
    for _ in range(200):
        if not len(outbox):
            break
        await asyncio.sleep(0.005)
    outbox.close()
    await runner
    assert [f[:8] for f in socket.sent[1:]] == [f"{n:08d}" for n in range(1984, 2000)]


async def test_the_budget_is_bytes_whatever_the_topics() -> None:
    socket = StalledSocket()
    outbox = Outbox(socket.send, thin_max=16, max_bytes=1_000_000)
    runner = asyncio.create_task(outbox.run())
    for n in range(300):  # many topics, each under its count
        outbox.put(picture(n), f"/camera/c{n % 30}")
        outbox.put(f"event-{n}")
    assert outbox.queued_bytes <= 1_000_000
    socket.open.set()
    for _ in range(200):
        if not len(outbox):
            break
        await asyncio.sleep(0.005)
    outbox.close()
    await runner
    events = [f for f in socket.sent if f.startswith("event")]
    assert events == [f"event-{n}" for n in range(300)]  # reliable frames all kept, in order
    pictures = [int(f[:8]) for f in socket.sent if not f.startswith("event")]
    assert pictures == sorted(pictures) and pictures[-1] == 299  # the newest kept


async def test_reliable_frames_past_the_budget_close_the_slow_client() -> None:
    socket = StalledSocket()
    outbox = Outbox(socket.send, max_bytes=100_000)
    runner = asyncio.create_task(outbox.run())
    for n in range(20):
        outbox.put(f"event-{n}-" + "e" * 10_000)
    await asyncio.wait_for(runner, 30)
    assert outbox.overflowed and outbox.queued_bytes == 0
