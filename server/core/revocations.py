"""Tells open websockets that a user's credentials may have changed (logout, role change).

In-process only; a listener re-checks its credential against the database and closes its
socket if it no longer holds. Sockets also re-check on a timer, which covers other processes.
"""

from __future__ import annotations

from collections import defaultdict
from collections.abc import Callable

Listener = Callable[[], None]


class Revocations:
    def __init__(self) -> None:
        self._listeners: defaultdict[int, set[Listener]] = defaultdict(set)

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

    def notify(self, user_id: int) -> None:
        for listener in list(self._listeners.get(user_id, ())):
            listener()
