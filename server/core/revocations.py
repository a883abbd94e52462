"""Tells whoever holds a user's credentials that they may have changed (logout, role change).

In-process only. `notify` runs once the change has committed and before its response is sent,
so nothing this process answers afterwards rests on the old credentials:
an open socket's listener re-checks its credential against the database and closes the
socket if it no longer holds. `server.accounts.revoking` notifies from the commit itself.
Other processes learn of a change by their timers: sockets re-check.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable

from server.core.changes import ChangeClock

Listener = Callable[[], None]


class Revocations:
    def __init__(self) -> None:
        self._listeners: defaultdict[int, set[Listener]] = defaultdict(set)
        self._changes: ChangeClock[int] = ChangeClock()  # by user id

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
        self._changes.record((user_id,))
        for listener in list(self._listeners.get(user_id, ())):
            listener()
