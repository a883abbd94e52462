"""Answers to reads kept until a table they were read from changes, or `ttl_s` has passed.

An entry is stored with the tables it was read from and the `TableChanges` mark taken when its
transaction began; it is served while none of those tables has changed since (as this process
sees it: see `server.core.changes`). Its lifetime, `ttl_s`, bounds how late changes made by
other processes show: an entry older than that (or a little younger, see
`server.core.lifetimes`) is served while a read refreshes it behind the request (so expiry
never makes a caller wait), and one older than twice that is not served at all. The key
must name everything else the answer depends on, such as who asks and which page.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Awaitable, Callable, Hashable
from dataclasses import dataclass

from sqlalchemy.ext.asyncio import AsyncSession

from server.core.bounded import BoundedDict
from server.core.changes import begin_mark, changed_in
from server.core.database import Database
from server.core.lifetimes import Lifetime
from server.core.single_flight import SingleFlight

Read = Callable[[AsyncSession], Awaitable[bytes]]
log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class _Entry:
    value: bytes
    tables: frozenset[str]
    mark: int
    lifetime: Lifetime


class ReadCache:
    def __init__(self, db: Database, ttl_s: float, max_entries: int = 10_000) -> None:
        self._db = db
        self._changes = db.changes
        self._ttl_s = ttl_s
        self._entries: BoundedDict[Hashable, _Entry] = BoundedDict(max_entries)
        self._flights: SingleFlight[bytes] = SingleFlight()
        self.hits = self.misses = 0

    async def fetch(
        self,
        key: Hashable,
        tables: frozenset[str],
        read: Read,
    ) -> bytes:
        """The cached answer for `key`, else `read(session)` in a unit of work of its own,
        stored. Concurrent misses share one read, but only one that began after the latest
        change to `tables`: whoever has seen a change never gets an answer from before it."""
        value = self.fetch_cached(key, tables, read)
        if value is not None:
            return value
        self.misses += 1
        flight = (key, self._changes.version(tables))
        return await self._flights.run(flight, lambda: self._read(key, tables, read))

    def fetch_cached(self, key: Hashable, tables: frozenset[str], read: Read) -> bytes | None:
        """`fetch` from the cache alone: the answer it would serve without waiting (while
        `read` refreshes it behind the caller when past its lifetime), else None."""
        cached = self._cached(key)
        if cached is None:
            return None
        value, stale = cached
        self.hits += 1
        if stale:
            flight = (key, self._changes.version(tables))
            self._flights.start(flight, lambda: self._refresh(key, tables, read))
        return value

    def _cached(self, key: Hashable) -> tuple[bytes, bool] | None:
        """(answer, stale) while none of its tables changed and it is younger than twice
        its lifetime (stale past once); else None, and the entry is dropped."""
        entry = self._entries.get(key)
        if entry is None:
            return None
        now = time.monotonic()
        if now > entry.lifetime.expires_at or self._changes.changed_since(entry.tables, entry.mark):
            del self._entries[key]
            return None
        return entry.value, now > entry.lifetime.stale_at

    async def _read(self, key: Hashable, tables: frozenset[str], read: Read) -> bytes:
        async with self._db.transaction() as session:
            value = await read(session)
            self.put(session, key, tables, value)
        return value

    async def _refresh(self, key: Hashable, tables: frozenset[str], read: Read) -> bytes:
        try:
            return await self._read(key, tables, read)
        except Exception:
            log.warning("refreshing a cached read failed; dropped it", exc_info=True)
            self._entries.pop(key, None)
            raise

    def put(
        self, session: AsyncSession, key: Hashable, tables: frozenset[str], value: bytes
    ) -> None:
        """Keeps `value`, read in `session`'s current transaction from `tables`."""
        mark = begin_mark(session.sync_session)
        if self._ttl_s <= 0 or mark is None or self._changes.changed_since(tables, mark):
            return
        if tables & changed_in(session.sync_session):  # read its own, uncommitted, writes
            return
        self._entries.store(
            key, _Entry(value, tables, mark, Lifetime.starting(time.monotonic(), self._ttl_s))
        )

    def clear(self) -> None:
        self._entries.clear()

    async def aclose(self) -> None:
        """Stops the reads still going (refreshes behind requests): the app is stopping."""
        await self._flights.aclose()

    def __len__(self) -> int:
        return len(self._entries)
