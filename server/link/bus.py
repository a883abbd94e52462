"""The message bus between the delay lines and the connections that receive their messages.

The contract is fire-and-forget: `publish` hands a frame on and says nothing about who got it.
Whether a stored message reached its receiver is confirmed by the receiving side, through
`deliver`'s `confirm` callback: True once some receiver (on whichever process) took the frame,
False when none did. The hub keeps a message waiting (store and forward) on False, and
delivers it when `on_receiver` says a receiver of its channel appeared.

`InProcessBus` is the embedded default (one server process): its handlers run synchronously,
so it confirms before `deliver` returns. `server.link.redis_bus.RedisBus`
(`MARSYARD_BUS_URL=redis://...`) implements the same calls across processes.

Channels: `run:{run_id}:{topic}` (the delayed stream viewers of a run subscribe to),
`live:{run_id}:{topic}` (the same stream undelayed, for a teacher's overview),
`rover:{rover_id}:{topic}` (what reaches the rover), `conn:{conn_id}` (one connection).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

# a receiver gets the frame and whether it may be thinned (newest wins) when it is slow
Handler = Callable[[str, bool], None]
# told whether a receiver took a delivered frame (True) or none did (False)
Confirm = Callable[[bool], None]
# told the name of a channel that just gained a receiver somewhere
ReceiverListener = Callable[[str], None]


class Bus(Protocol):
    def publish(self, channel: str, frame: str, thin: bool = False) -> None:
        """Hands `frame` to every receiver of `channel`, wherever it is (fire-and-forget)."""
        ...

    def deliver(self, channel: str, frame: str, confirm: Confirm, key: str | None = None) -> None:
        """Hands `frame` on like `publish`; `confirm` is called once, with whether some
        receiver took it (possibly before this returns). A frame delivered again under the
        same `key` (its message id: a delivery whose confirmation was lost is tried again)
        reaches a receiver that took it once only, and is confirmed as taken."""
        ...

    def subscribe(self, channel: str, handler: Handler) -> Callable[[], None]:
        """Registers `handler`; returns the function that unregisters it."""
        ...

    def receivers(self, channel: str) -> int:
        """Receivers this process holds (a hint for skipping work, never a delivery proof)."""
        ...

    def may_have_receivers(self, channel: str) -> bool:
        """Whether publishing on `channel` could reach anyone (False only when sure not)."""
        ...

    def on_receiver(self, listener: ReceiverListener) -> Callable[[], None]:
        """Calls `listener(channel)` when a channel gains a receiver on another process (the
        local ones are flushed by whoever subscribed); returns the unregister function."""
        ...

    async def start(self) -> None: ...

    async def stop(self) -> None: ...


class InProcessBus:
    """Handlers are called synchronously and must not block (they only enqueue)."""

    def __init__(self) -> None:
        self._handlers: dict[str, list[Handler]] = {}

    def _hand(self, channel: str, frame: str, thin: bool) -> int:
        handlers = self._handlers.get(channel)
        if not handlers:
            return 0
        for handler in handlers:
            handler(frame, thin)
        return len(handlers)

    def publish(self, channel: str, frame: str, thin: bool = False) -> None:
        self._hand(channel, frame, thin)

    def deliver(self, channel: str, frame: str, confirm: Confirm, key: str | None = None) -> None:
        # confirmed before this returns: a confirmation is never lost, nothing comes twice
        confirm(self._hand(channel, frame, False) > 0)

    def subscribe(self, channel: str, handler: Handler) -> Callable[[], None]:
        # copy on write: a handler may unsubscribe while a publish iterates
        self._handlers[channel] = [*self._handlers.get(channel, ()), handler]

        def unsubscribe() -> None:
            handlers = [h for h in self._handlers.get(channel, ()) if h is not handler]
            if handlers:
                self._handlers[channel] = handlers
            else:
                self._handlers.pop(channel, None)

        return unsubscribe

    def receivers(self, channel: str) -> int:
        return len(self._handlers.get(channel, ()))

    def may_have_receivers(self, channel: str) -> bool:
        return channel in self._handlers

    def on_receiver(self, listener: ReceiverListener) -> Callable[[], None]:
        return lambda: None  # one process: whoever subscribes flushes

    async def start(self) -> None:
        pass

    async def stop(self) -> None:
        pass


def bus_from_url(url: str) -> Bus:
    """`memory://` (or empty): the in-process bus; `redis://` / `rediss://`: a Redis
    backplane (the `redis` extra)."""
    scheme = url.split("://", 1)[0].lower() if "://" in url else url.lower()
    if scheme in ("", "memory"):
        return InProcessBus()
    if scheme in ("redis", "rediss", "unix"):
        from server.link.redis_bus import RedisBus

        return RedisBus(url)
    raise ValueError(f"MARSYARD_BUS_URL: unknown scheme {scheme!r} (memory:// or redis://)")
