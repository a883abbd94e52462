"""Who holds which link connections in this process, by the keys a flood keeps out.

A connection is filed under its flood keys ("user:ID", "rover:ID", "credential:DIGEST") while
its frames are pumped. A flood closes every connection under the flooder's keys: a look-up of
those few keys, whatever the number of connections open (no scan of them all).

A sender's connections (its first key: the person or the rover) also share one allowance
of frames and one budget of refusals (`SenderFrames`): ten sockets of one person are judged
as one sender, not as ten with a burst each. The allowance outlives the sender's last
connection until it has refilled: a rover's one socket that floods, closes and connects
again, over and over before it is judged flooding, got a whole new burst parsed on every
connection (800 frames), and its refusals started again from nothing, so it never was.
Once refilled, the allowance is forgotten (what a sender that has gone leaves behind is
bounded by the senders that connected in the last few seconds).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import Generic, TypeVar

from server.link.protocol import RateLimiter

C = TypeVar("C")

# a sender's connections together may send this many times what one may: several tabs of a
# person (or a rover reconnecting) are within it, ten sockets flooding are not
SENDER_FRAME_SHARE = 2.0
# allowances of senders gone, not yet refilled, held before the refilled ones are swept away
GONE_SWEPT_PAST = 64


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

    def full_at(self) -> float:
        """When both buckets will be full again (as a sender that never sent has them)."""
        return max(_full_at(self.frames), _full_at(self.refusals))


def _full_at(bucket: RateLimiter) -> float:
    if bucket.tokens < 0:  # never used
        return bucket.updated_at
    return bucket.updated_at + (bucket.burst - bucket.tokens) / bucket.rate_per_s


class Senders(Generic[C]):
    def __init__(self, clock: Callable[[], float] = time.monotonic) -> None:
        self.clock = clock
        self._by_key: dict[str, set[C]] = {}
        self._frames: dict[str, SenderFrames] = {}
        # allowances of senders with no connection open, kept until refilled: key -> when;
        # swept of the refilled ones when it passes `_sweep_at` (then twice what is left)
        self._gone: dict[str, float] = {}
        self._sweep_at = GONE_SWEPT_PAST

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
                    self._left(key)

    def _left(self, key: str) -> None:
        """`key`'s last connection closed: its allowance is kept until it has refilled."""
        shared = self._frames.get(key)
        if shared is None:
            return
        now = self.clock()
        full_at = shared.full_at()
        if full_at <= now:
            del self._frames[key]
        else:
            self._gone[key] = full_at
        if len(self._gone) > self._sweep_at:
            self._forget_refilled(now)

    def _forget_refilled(self, now: float) -> None:
        for key, full_at in list(self._gone.items()):
            if full_at <= now:
                del self._gone[key]
                self._frames.pop(key, None)
        # amortised: the next sweep once as many more have gone as are still waiting
        self._sweep_at = max(GONE_SWEPT_PAST, 2 * len(self._gone))

    def under(self, keys: Iterable[str]) -> set[C]:
        """Every connection filed under any of `keys`."""
        found: set[C] = set()
        for key in keys:
            found |= self._by_key.get(key, set())
        return found

    def frames_of(self, key: str, per_s: float, burst: float) -> SenderFrames:
        """The allowance shared by the connections filed under `key` (made on first asking,
        from one connection's limits; kept after the key's last connection until refilled)."""
        self._gone.pop(key, None)
        shared = self._frames.get(key)
        if shared is None:
            shared = self._frames[key] = SenderFrames.for_connection_limits(per_s, burst)
        return shared

    def keys(self) -> int:
        """How many keys hold connections (a closed connection leaves none behind)."""
        return len(self._by_key)

    def allowances(self) -> int:
        """How many senders' allowances are held: those with connections open, and those
        gone less than a refill ago."""
        return len(self._frames)
