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

import asyncio
import time
from collections import deque
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from typing import Generic, TypeVar

from server.link.protocol import RateLimiter

C = TypeVar("C")

# a sender's connections together may send this many times what one may: several tabs of a
# person are within it, ten sockets flooding are not. A rover holds one connection at a time
# (a newer one replaces the older), so its share is one connection's (`ONE_CONNECTION`): a
# rover that floods, closes and connects again had twice its burst parsed before
SENDER_FRAME_SHARE = 2.0
ONE_CONNECTION = 1.0
# refusals a sender may have before it is flooding, in bursts of its frames: a client whose
# frames past its burst are dropped has lost them already, and each dropped frame still
# costs the server its read from the socket (about 20 us in uvicorn's websocket protocol
# and starlette, measured in bench/abuse.py's floods, against 1.5 us of our own check): with
# two bursts a flood was read for twice as long before it was closed
REFUSAL_BURSTS = 1.0
# allowances of senders gone, not yet refilled, held before the refilled ones are swept away
GONE_SWEPT_PAST = 64


@dataclass
class SenderFrames:
    """What all of one sender's connections may send (`frames`) and have refused before it
    is flooding (`refusals`: `REFUSAL_BURSTS` of one connection's bursts, as one connection
    has alone)."""

    frames: RateLimiter
    refusals: RateLimiter
    # this turn of the event loop is taken by one of the sender's frames (cleared at the
    # next, which goes to the first of its connections waiting for one)
    turn_taken: bool = False
    _waiting: deque[asyncio.Future[None]] = field(default_factory=deque)

    @classmethod
    def for_connection_limits(
        cls, per_s: float, burst: float, share: float = SENDER_FRAME_SHARE
    ) -> SenderFrames:
        return cls(
            frames=RateLimiter(share * per_s, share * burst),
            refusals=RateLimiter(per_s, REFUSAL_BURSTS * burst),
        )

    async def turn(self) -> None:
        """Wait until one of the sender's frames may be handled: one a turn of the loop over
        all its connections, in the order they asked (`LinkConnection.handle`). A sender
        with one connection never waits: its frames come a turn apart anyway."""
        if not self.turn_taken and not self._waiting:
            self._take_turn()
            return
        waiter = asyncio.get_running_loop().create_future()
        self._waiting.append(waiter)
        await waiter  # the turn was taken for it

    def _take_turn(self) -> None:
        self.turn_taken = True
        asyncio.get_running_loop().call_soon(self._next_turn)

    def _next_turn(self) -> None:
        self.turn_taken = False
        while self._waiting:
            waiter = self._waiting.popleft()
            if not waiter.done():  # (a connection closed while it waited)
                waiter.set_result(None)
                self._take_turn()
                return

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

    def frames_of(
        self, key: str, per_s: float, burst: float, share: float = SENDER_FRAME_SHARE
    ) -> SenderFrames:
        """The allowance shared by the connections filed under `key` (made on first asking,
        from one connection's limits times `share`; kept after the key's last connection
        until refilled)."""
        self._gone.pop(key, None)
        shared = self._frames.get(key)
        if shared is None:
            shared = self._frames[key] = SenderFrames.for_connection_limits(per_s, burst, share)
        return shared

    def keys(self) -> int:
        """How many keys hold connections (a closed connection leaves none behind)."""
        return len(self._by_key)

    def allowances(self) -> int:
        """How many senders' allowances are held: those with connections open, and those
        gone less than a refill ago."""
        return len(self._frames)
