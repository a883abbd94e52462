"""The message bus between the delay lines and the connections that receive their messages.

`InProcessBus` is the embedded default (one server process). A Redis or NATS backplane
implements the same three calls so that a rover connected to one process reaches a viewer
connected to another; `publish` then counts the receivers that process knows of.

Channels: `run:{run_id}:{topic}` (the delayed stream viewers of a run subscribe to),
`live:{run_id}:{topic}` (the same stream undelayed, for a teacher's overview),
`rover:{rover_id}:{topic}` (what reaches the rover), `conn:{conn_id}` (one connection).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

# a receiver gets the frame and whether it may be thinned (newest wins) when it is slow
Handler = Callable[[str, bool], None]


class Bus(Protocol):
    def publish(self, channel: str, frame: str, thin: bool = False) -> int:
        """Hands `frame` to every receiver of `channel`; returns how many there were."""
        ...

    def subscribe(self, channel: str, handler: Handler) -> Callable[[], None]:
        """Registers `handler`; returns the function that unregisters it."""
        ...

    def receivers(self, channel: str) -> int: ...


class InProcessBus:
    """Handlers are called synchronously and must not block (they only enqueue)."""

    def __init__(self) -> None:
        self._handlers: dict[str, list[Handler]] = {}

    def publish(self, channel: str, frame: str, thin: bool = False) -> int:
        handlers = self._handlers.get(channel)
        if not handlers:
            return 0
        for handler in handlers:
            handler(frame, thin)
        return len(handlers)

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
