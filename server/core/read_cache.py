"""The server's one cache of rows read from its database, kept while the database says they
are current: the credentials found valid, and the missions and class members as their lists
show them.

Each kind of row rests on one change counter (`server.core.change_counters`), which the
database's own triggers tick whoever writes the rows: a router, the command line, another
server process. It belongs to the database (`Database.cache`: every caller's unit of work
reaches it, `cache_of`). A reader takes the unit of work's `counters` (read once a unit, before
anything else of it, so a change committed before the unit began is always seen), asks
`get`, and on a miss reads the rows and `keep`s them. Once a counter has moved, everything
kept of its kind is dropped: nothing is answered from rows older than the last change.
What is kept is a reading, not a verdict: the callers check again, at each use, whatever
depends on the time (an expiry).

Bounded: at most `size` entries of a kind (the oldest go first), and at most `per_owner` of
one owner (a person's credentials: one opening many sessions cannot push the others out;
further ones are read each time, as without a cache).
"""

from __future__ import annotations

from collections import Counter
from collections.abc import Awaitable, Callable, Hashable, Iterable, Sequence
from dataclasses import dataclass, field
from typing import Any

import orjson
from sqlalchemy.ext.asyncio import AsyncSession

from server.core.change_counters import Counters, read_counters
from server.core.unit_of_work import READ_CACHE_KEY


def cache_of(session: AsyncSession) -> ReadCache | None:
    """The cache of `session`'s database (None: a session not made by a `Database`)."""
    return session.info.get(READ_CACHE_KEY)


async def page_of_kept_json(
    session: AsyncSession,
    name: str,
    read_keys: Callable[[], Awaitable[tuple[Sequence[Hashable], int]]],
    read_items: Callable[[], Awaitable[tuple[list[dict[str, Any]], int]]],
    key_of: Callable[[dict[str, Any]], Hashable],
    write: Callable[[dict[str, Any]], orjson.Fragment],
) -> tuple[list[orjson.Fragment], int]:
    """A page of a list whose items show the same to everyone who sees them, as JSON (each
    item `write`n), and the list's total: `read_keys` (the page's keys and the total, read
    on every request: who sees what is the database's answer each time), then the JSON kept
    of each key under `name`. A page with one key not kept is read whole (`read_items`,
    each item's key `key_of`) and kept."""
    cache = cache_of(session)
    counters = None if cache is None else await cache.counters(session)
    if cache is not None and counters is not None:
        keys, total = await read_keys()
        kept: list[orjson.Fragment] | None = cache.get_all(name, keys, counters)
        if kept is not None:
            return kept, total
    items, total = await read_items()
    written = [write(item) for item in items]
    if cache is not None:
        for item, json in zip(items, written, strict=True):
            cache.keep(name, key_of(item), counters, json)
    return written, total


@dataclass(slots=True)
class _Kind:
    at: int | None = None  # the counter every entry was read at
    entries: dict[Hashable, tuple[Any, Hashable]] = field(default_factory=dict)  # (value, owner)
    owners: Counter[Hashable] = field(default_factory=Counter)

    def clear(self) -> None:
        self.entries.clear()
        self.owners.clear()

    def forget(self, key: Hashable) -> None:
        _value, owner = self.entries.pop(key)
        if owner is not None:
            self.owners[owner] -= 1
            if not self.owners[owner]:
                del self.owners[owner]


class ReadCache:
    def __init__(self, size: int = 10_000, per_owner: int = 8) -> None:
        self.size, self.per_owner = size, per_owner
        self._kinds: dict[str, _Kind] = {}

    async def counters(self, session: AsyncSession) -> Counters | None:
        """The counters as `session`'s unit of work sees them, for `get` and `keep`; kinds
        whose counter moved are emptied. None: nothing to use or keep (a unit that wrote, a
        database without counters)."""
        counters = await read_counters(session)
        if not counters:
            return None
        for name, counter in counters.items():
            kind = self._kinds.get(name)
            if kind is None:
                kind = self._kinds[name] = _Kind()
            if kind.at is None or counter > kind.at:
                kind.clear()
                kind.at = counter
        return counters

    def get(self, name: str, key: Hashable, counters: Counters | None) -> Any | None:
        kind = self._current(name, counters)
        if kind is None:
            return None
        found = kind.entries.get(key)
        return None if found is None else found[0]

    def get_all(
        self, name: str, keys: Iterable[Hashable], counters: Counters | None
    ) -> list[Any] | None:
        """The values kept of every one of `keys`, in their order; None if one is not kept."""
        kind = self._current(name, counters)
        if kind is None:
            return None
        entries = kind.entries
        try:
            return [entries[key][0] for key in keys]
        except KeyError:
            return None

    def keep(
        self,
        name: str,
        key: Hashable,
        counters: Counters | None,
        value: Any,
        owner: Hashable = None,
        *,
        replace: bool = False,
    ) -> None:
        """Keep `value`, read after `counters` were; `replace`: over what is kept already
        (a value this process has just written)."""
        kind = self._current(name, counters)
        if kind is None:
            return
        if key in kind.entries:
            if replace:
                kind.entries[key] = (value, kind.entries[key][1])
            return
        if owner is not None and kind.owners[owner] >= self.per_owner:
            return
        if len(kind.entries) >= self.size:
            kind.forget(next(iter(kind.entries)))
        kind.entries[key] = (value, owner)
        if owner is not None:
            kind.owners[owner] += 1

    def clear(self) -> None:
        """Forget everything kept (it is read again as needed)."""
        for kind in self._kinds.values():
            kind.clear()

    def size_of(self, name: str) -> int:
        kind = self._kinds.get(name)
        return 0 if kind is None else len(kind.entries)

    def _current(self, name: str, counters: Counters | None) -> _Kind | None:
        """The kind, if `counters` are those its entries were read at. (Older: a unit that
        began before the latest change, which must neither use nor keep anything.)"""
        if counters is None:
            return None
        kind = self._kinds.get(name)
        if kind is None or kind.at is None or counters.get(name) != kind.at:
            return None
        return kind
