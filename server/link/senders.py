"""Who holds which link connections in this process, by the keys a flood keeps out.

A connection is filed under its flood keys ("user:ID", "rover:ID", "credential:DIGEST") while
its frames are pumped. A flood closes every connection under the flooder's keys: a look-up of
those few keys, whatever the number of connections open (no scan of them all).

A sender's connections (its first key: the person or the rover) also share one allowance
of frames and one budget of refusals (`SenderFrames`), kept while any of them is open: ten
sockets of one person are judged as one sender, not as ten with a burst each.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from typing import Generic, TypeVar

from server.link.protocol import RateLimiter

C = TypeVar("C")

# a sender's connections together may send this many times what one may: several tabs of a
# person (or a rover reconnecting) are within it, ten sockets flooding are not
SENDER_FRAME_SHARE = 2.0


@dataclass
class SenderFrames:
    """What all of one sender's connections may send (`frames`) and have refused before it
    is flooding (`refusals`: two of one connection's bursts, as one connection had alone)."""

    frames: RateLimiter
    refusals: RateLimiter

    @classmethod
    def for_connection_limits(cls, per_s: float, burst: float) -> SenderFrames:
        return cls(
            frames=RateLimiter(SENDER_FRAME_SHARE * per_s, SENDER_FRAME_SHARE * burst),
            refusals=RateLimiter(per_s, 2 * burst),
        )


class Senders(Generic[C]):
    def __init__(self) -> None:
        self._by_key: dict[str, set[C]] = {}
        self._frames: dict[str, SenderFrames] = {}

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
                    self._frames.pop(key, None)

    def under(self, keys: Iterable[str]) -> set[C]:
        """Every connection filed under any of `keys`."""
        found: set[C] = set()
        for key in keys:
            found |= self._by_key.get(key, set())
        return found

    def frames_of(self, key: str, per_s: float, burst: float) -> SenderFrames:
        """The allowance shared by the connections filed under `key` (made on first asking,
        from one connection's limits; dropped with the key's last connection)."""
        shared = self._frames.get(key)
        if shared is None:
            shared = self._frames[key] = SenderFrames.for_connection_limits(per_s, burst)
        return shared

    def keys(self) -> int:
        """How many keys hold connections (a closed connection leaves none behind)."""
        return len(self._by_key)
