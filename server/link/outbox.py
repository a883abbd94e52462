"""One connection's bounded outgoing queue and the task that writes it to the socket.

Reliable frames (commands, events, statuses, service replies) keep their order and are never
dropped: past `reliable_max` queued, or past `max_bytes` of them, the connection is declared
too slow and closed (what it missed stays in the table). Thinnable frames (telemetry,
pictures) keep at most `thin_max` per topic: the oldest queued one of that topic is dropped
when a newer one comes (newest wins), and the oldest thinnable ones of any topic go while
the queue holds more than `max_bytes`. A dropped frame's text is released at once (a stalled
viewer of a 4 MB/s camera holds its budget, not the stream), and the queue is compacted once
dead entries outnumber the living, so its length stays bounded too.
Frames are text (JSON) or bytes (a subscription's CBOR form).
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Awaitable, Callable


class _Entry:
    __slots__ = ("frame", "key", "size")

    def __init__(self, frame: str | bytes, key: str | None) -> None:
        self.frame: str | bytes | None = frame
        self.key = key
        self.size = len(frame)


class Outbox:
    def __init__(
        self,
        send: Callable[[str | bytes], Awaitable[None]],
        *,
        reliable_max: int = 10_000,
        thin_max: int = 16,
        max_bytes: int = 8 * 1024 * 1024,
    ) -> None:
        self._send = send
        self.reliable_max = reliable_max
        self.thin_max = thin_max
        self.max_bytes = max_bytes
        self._queue: deque[_Entry] = deque()
        self._by_key: dict[str, deque[_Entry]] = {}
        self._thin: deque[_Entry] = deque()  # thinnable entries, oldest first (some dead)
        self._reliable = 0
        self._dead = 0
        self.queued_bytes = 0  # characters of the frames alive in the queue
        self._wake = asyncio.Event()
        self.closed = False
        self.overflowed = False
        self.sent = 0
        self.thinned = 0

    def put(
        self, frame: str | bytes, thin_key: str | None = None, thin_max: int | None = None
    ) -> None:
        """Queue a frame (never blocks). `thin_key` (a topic) makes it thinnable."""
        if self.closed:
            return
        entry = _Entry(frame, thin_key)
        self.queued_bytes += entry.size
        if thin_key is None:
            self._reliable += 1
            if self._reliable > self.reliable_max:
                self._overflow()
                return
        else:
            same = self._by_key.get(thin_key)
            if same is None:
                same = self._by_key[thin_key] = deque()
            same.append(entry)
            self._thin.append(entry)
            if len(same) > (thin_max or self.thin_max):
                self._drop(same.popleft())
        self._queue.append(entry)
        self._keep_within_budget()
        self._wake.set()

    def _overflow(self) -> None:
        self.overflowed = True
        self.closed = True
        self._queue.clear()
        self._thin.clear()
        self._by_key.clear()
        self.queued_bytes = 0
        self._wake.set()

    def _drop(self, entry: _Entry) -> None:
        """Forget a thinnable frame now (its place in the queue stays, empty, until compacted)."""
        if entry.frame is None:
            return
        entry.frame = None
        self.queued_bytes -= entry.size
        self.thinned += 1
        self._dead += 1

    def _keep_within_budget(self) -> None:
        thin = self._thin
        while self.queued_bytes > self.max_bytes and thin:
            entry = thin.popleft()
            if entry.frame is not None:
                assert entry.key is not None
                self._by_key[entry.key].remove(entry)  # the oldest of its key: at the left
                self._drop(entry)
        if self.queued_bytes > self.max_bytes:  # reliable frames alone: the client is too slow
            self._overflow()
            return
        if self._dead > 64 and self._dead > len(self._queue) // 2:
            self._queue = deque(e for e in self._queue if e.frame is not None)
            self._thin = deque(e for e in self._thin if e.frame is not None)
            self._dead = 0

    def __len__(self) -> int:
        return len(self._queue) - self._dead

    def close(self) -> None:
        self.closed = True
        self._wake.set()

    async def run(self) -> None:
        """Writes queued frames until closed; returns when closed (or raises on a send error)."""
        while not self.closed:
            queue = self._queue
            if not queue:
                self._wake.clear()
                await self._wake.wait()
                continue
            entry = queue.popleft()
            frame = entry.frame
            if frame is None:
                self._dead -= 1
                continue
            if entry.key is None:
                self._reliable -= 1
            else:
                self._by_key[entry.key].popleft()
                thin = self._thin
                while thin[0] is not entry:  # dropped ones: the oldest living one is this
                    thin.popleft()
                thin.popleft()
            entry.frame = None
            self.queued_bytes -= entry.size
            await self._send(frame)
            self.sent += 1
