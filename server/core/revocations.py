"""Tells whoever holds a user's credentials that they may have changed (logout, role change).

`notify` runs once the change has committed and before its response is sent,
so nothing this process answers afterwards rests on the old credentials:
an open socket's listener re-checks its credential against the database and closes the
socket if it no longer holds. `server.accounts.revoking` notifies from the commit itself.
Other processes hear of it over the bus (`connect`): each change is broadcast on
`REVOKED_CHANNEL` and every other process's sockets re-check there, within the bus's
latency. Their timers stay the fallback.
"""

from __future__ import annotations

import logging
import uuid
from collections import defaultdict
from collections.abc import Callable
from typing import Protocol

from server.core.changes import ChangeClock

log = logging.getLogger(__name__)

Listener = Callable[[], None]
REVOKED_CHANNEL = "revoked"


class Broadcast(Protocol):
    """What of the bus revocations use (the link's `Bus` is one)."""

    def publish(self, channel: str, frame: str, thin: bool = False) -> None: ...

    def subscribe(
        self, channel: str, handler: Callable[[str, bool], None]
    ) -> Callable[[], None]: ...


class Revocations:
    def __init__(self) -> None:
        self._listeners: defaultdict[int, set[Listener]] = defaultdict(set)
        self._changes: ChangeClock[int] = ChangeClock()  # by user id
        self._origin = uuid.uuid4().hex  # our own broadcasts come back on a local bus
        self._bus: Broadcast | None = None

    def connect(self, bus: Broadcast) -> Callable[[], None]:
        """Broadcast this process's changes on `bus` and apply the others'; returns the
        disconnect function."""
        self._bus = bus
        unsubscribe = bus.subscribe(REVOKED_CHANNEL, self._heard)

        def disconnect() -> None:
            self._bus = None
            unsubscribe()

        return disconnect

    def _heard(self, frame: str, _thin: bool) -> None:
        origin, _, user = frame.partition(" ")
        if origin == self._origin:
            return
        try:
            user_id = int(user)
        except ValueError:
            log.warning("revocations: a broadcast that names no user: %r", frame[:80])
            return
        self._apply(user_id)

    def subscribe(self, user_id: int, listener: Listener) -> Callable[[], None]:
        """Calls `listener` whenever `user_id` changes; returns the unsubscribe function."""
        self._listeners[user_id].add(listener)

        def unsubscribe() -> None:
            listeners = self._listeners.get(user_id)
            if listeners is not None:
                listeners.discard(listener)
                if not listeners:
                    del self._listeners[user_id]

        return unsubscribe

    def mark(self) -> int:
        """Take before reading credentials; `changed_since(user_id, mark)` then tells whether
        what was read may already be out of date."""
        return self._changes.mark()

    def changed_since(self, user_id: int, mark: int) -> bool:
        return self._changes.changed_since((user_id,), mark)

    def notify(self, user_id: int) -> None:
        self._apply(user_id)
        if self._bus is not None:
            self._bus.publish(REVOKED_CHANNEL, f"{self._origin} {user_id}")

    def _apply(self, user_id: int) -> None:
        self._changes.record((user_id,))
        for listener in list(self._listeners.get(user_id, ())):
            listener()
