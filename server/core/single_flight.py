"""Concurrent requests for the same thing share one run of the work that produces it.

When a cached answer expires under load, every request in flight misses at once; without
this, each would run the same query (fifty at a time in bench/api.py), and the tail latency
would be theirs added up.
"""

from __future__ import annotations

import asyncio
from collections.abc import Awaitable, Callable, Hashable
from typing import Generic, TypeVar

V = TypeVar("V")


class SingleFlight(Generic[V]):
    def __init__(self) -> None:
        self._running: dict[Hashable, asyncio.Future[V]] = {}

    async def run(self, key: Hashable, work: Callable[[], Awaitable[V]]) -> V:
        """The result of `work()`, or of the run already going for `key` (its exception too).

        The work runs in a task of its own, so a caller that is cancelled (its client went
        away) cancels neither the work nor the others waiting for it."""
        return await asyncio.shield(self.start(key, work))

    def start(self, key: Hashable, work: Callable[[], Awaitable[V]]) -> asyncio.Future[V]:
        """Starts `work()` for `key` unless a run is going; returns that run, not awaited."""
        running = self._running.get(key)
        if running is None:
            running = asyncio.ensure_future(work())
            self._running[key] = running
            running.add_done_callback(lambda done: self._finished(key, done))
        return running

    async def aclose(self, grace_s: float = 1.0) -> None:
        """Waits up to `grace_s` for the runs still going (a refresh takes milliseconds), then
        cancels the rest and waits for them: before what they use goes away. (A read cut off
        mid-query leaves its connection to be reset, and the pool logs that as an error.)"""
        running = list(self._running.values())
        if not running:
            return
        _done, pending = await asyncio.wait(running, timeout=grace_s)
        for future in pending:
            future.cancel()
        await asyncio.gather(*running, return_exceptions=True)

    def _finished(self, key: Hashable, done: asyncio.Future[V]) -> None:
        if self._running.get(key) is done:
            del self._running[key]
        if not done.cancelled():
            done.exception()  # retrieved: if every caller was cancelled, nobody else would

    def __len__(self) -> int:
        return len(self._running)
