"""Who holds which link connections in this process, by the keys a flood keeps out.

A connection is filed under its flood keys ("user:ID", "rover:ID", "credential:DIGEST") while
its frames are pumped. A flood closes every connection under the flooder's keys: a look-up of
those few keys, whatever the number of connections open (no scan of them all).
"""

from __future__ import annotations

from collections.abc import Iterable
from typing import Generic, TypeVar

C = TypeVar("C")


class Senders(Generic[C]):
    def __init__(self) -> None:
        self._by_key: dict[str, set[C]] = {}

    def add(self, conn: C, keys: Iterable[str]) -> None:
        for key in keys:
            self._by_key.setdefault(key, set()).add(conn)

    def discard(self, conn: C, keys: Iterable[str]) -> None:
        for key in keys:
            held = self._by_key.get(key)
            if held is not None:
                held.discard(conn)
                if not held:
                    del self._by_key[key]

    def under(self, keys: Iterable[str]) -> set[C]:
        """Every connection filed under any of `keys`."""
        found: set[C] = set()
        for key in keys:
            found |= self._by_key.get(key, set())
        return found

    def keys(self) -> int:
        """How many keys hold connections (a closed connection leaves none behind)."""
        return len(self._by_key)
