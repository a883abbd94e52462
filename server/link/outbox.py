"""One connection's bounded outgoing queue and the task that writes it to the socket.

Reliable frames (commands, events, statuses, service replies) keep their order and are never
dropped: past `reliable_max` queued the connection is declared too slow and closed (what it
missed stays in the table). Thinnable frames (telemetry, pictures) keep at most `thin_max`
per topic: the oldest queued one of that topic is dropped when a newer one comes (newest
wins), so a stalled viewer holds bounded memory and never slows the others.
Frames are text (JSON) or bytes (a subscription's CBOR form).
"""

from __future__ import annotations

import asyncio
from collections import deque
from collections.abc import Awaitable, Callable


class _Entry:
    __slots__ = ("alive", "frame", "key")

    def __init__(self, frame: str | bytes, key: str | None) -> None:
        self.frame = frame
        self.key = key
        self.alive = True


class Outbox:
    def __init__(
        self,
        send: Callable[[str | bytes], Awaitable[None]],
        *,
        reliable_max: int = 10_000,
        thin_max: int = 16,
    ) -> None:
        self._send = send
        self.reliable_max = reliable_max
        self.thin_max = thin_max
        self._queue: deque[_Entry] = deque()
        self._by_key: dict[str, deque[_Entry]] = {}
        self._reliable = 0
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
        if thin_key is None:
            self._reliable += 1
            if self._reliable > self.reliable_max:
                self.overflowed = True
                self.closed = True
                self._wake.set()
                return
        else:
            same = self._by_key.get(thin_key)
            if same is None:
                same = self._by_key[thin_key] = deque()
            same.append(entry)
            if len(same) > (thin_max or self.thin_max):
                same.popleft().alive = False
                self.thinned += 1
        self._queue.append(entry)
        self._wake.set()

    def __len__(self) -> int:
        return len(self._queue)

    def close(self) -> None:
        self.closed = True
        self._wake.set()

    async def run(self) -> None:
        """Writes queued frames until closed; returns when closed (or raises on a send error)."""
        queue = self._queue
        while not self.closed:
            if not queue:
                self._wake.clear()
                await self._wake.wait()
                continue
            entry = queue.popleft()
            if not entry.alive:
                continue
            if entry.key is None:
                self._reliable -= 1
            else:
                self._by_key[entry.key].popleft()
            await self._send(entry.frame)
            self.sent += 1
