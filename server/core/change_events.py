"""Change events: each commit through a `Database` that changed watched rows tells the bus.

The tables others follow (`WATCHED`: runs, rovers, missions, yards, users) each have a channel,
`changes:{table}`, whose frames are JSON `{"table": "runs", "ids": [3, 5]}`: the rows of that
table the commit inserted, updated or deleted. `"ids": null` means "some rows, unknown
which" (an ORM `update()` or `delete()` statement), and a receiver reloads all it holds.

The rows are collected per session as they are flushed (`server.core.changes`, the one
collector) and published once the commit has succeeded; a rollback forgets them. A write made
behind the server's back (the command line, another process on a bus that does not reach
this one, plain SQL) is not seen: whoever follows a table also re-reads it now and then, on a
slow fallback period.

Receivers are called as the bus calls them (synchronously, in-process): they must only note
the change and wake a task of their own (`ChangeWaiter` does that).
"""

from __future__ import annotations

import asyncio
import logging
from collections.abc import Callable, Iterable
from dataclasses import dataclass
from typing import TYPE_CHECKING

import orjson

from server.core.changes import Collected
from server.core.database import Database

if TYPE_CHECKING:
    from server.link.bus import Bus

log = logging.getLogger(__name__)

WATCHED = frozenset({"runs", "rovers", "missions", "yards", "users"})


def channel_of(table: str) -> str:
    return f"changes:{table}"


@dataclass(frozen=True)
class Change:
    """One commit's changes to one table: the ids of its rows, or None (unknown rows)."""

    table: str
    ids: frozenset[int] | None

    def frame(self) -> str:
        ids = None if self.ids is None else sorted(self.ids)
        return orjson.dumps({"table": self.table, "ids": ids}).decode()

    @classmethod
    def parse(cls, frame: str) -> Change:
        """The change of a frame; ValueError names what is wrong with a malformed one."""
        try:
            value = orjson.loads(frame)
        except orjson.JSONDecodeError as exc:
            raise ValueError(f"a change frame is not JSON: {exc}") from None
        if not isinstance(value, dict) or not isinstance(value.get("table"), str):
            raise ValueError("a change frame names no table")
        ids = value.get("ids")
        if ids is None:
            return cls(value["table"], None)
        if not isinstance(ids, list) or not all(type(i) is int for i in ids):
            raise ValueError("a change frame's ids are not a list of integers")
        return cls(value["table"], frozenset(ids))


class ChangeFeed:
    """Publishes the watched changes of `db`'s commits on `bus` (see the module)."""

    def __init__(self, db: Database, bus: Bus) -> None:
        self.bus = bus
        self._stop = db.on_change(self._committed)

    def close(self) -> None:
        """Commits from now on publish nothing."""
        self._stop()
        self._stop = lambda: None

    def _committed(self, collected: Collected) -> None:
        self.publish(Change(table, ids) for table, ids in collected.ids(WATCHED).items())

    def publish(self, changes: Iterable[Change]) -> None:
        for change in changes:
            try:
                self.bus.publish(channel_of(change.table), change.frame())
            except Exception:  # a receiver's fault must not undo a committed change's answer
                log.exception("publishing a change of %s failed", change.table)


class ChangeWaiter:
    """What changed in some tables since a task last looked, for a task that follows them:
    `subscribe` it to their channels, then `await wait(timeout_s)` and `take()`.

    `take()` gives, per table, the ids that changed (None: unknown rows, reload all)."""

    def __init__(self, bus: Bus, tables: Iterable[str]) -> None:
        self._loop = asyncio.get_running_loop()
        self._pending: dict[str, set[int] | None] = {}
        self._woken = asyncio.Event()
        self._unsubscribe = [
            bus.subscribe(channel_of(table), self._on_frame) for table in sorted(set(tables))
        ]

    def _on_frame(self, frame: str, _thin: bool) -> None:
        try:
            change = Change.parse(frame)
        except ValueError:
            log.warning("ignored a malformed change frame: %.200s", frame)
            return
        try:
            here = asyncio.get_running_loop() is self._loop
        except RuntimeError:
            here = False
        if here:
            self._note(change)
        else:  # committed in a worker thread: note it on our loop
            self._loop.call_soon_threadsafe(self._note, change)

    def _note(self, change: Change) -> None:
        if change.ids is None:
            self._pending[change.table] = None
        else:
            ids = self._pending.setdefault(change.table, set())
            if ids is not None:
                ids |= change.ids
        self._woken.set()

    async def wait(self, timeout_s: float) -> bool:
        """Until something changed (True) or `timeout_s` passed (False)."""
        try:
            await asyncio.wait_for(self._woken.wait(), timeout_s)
        except TimeoutError:
            return False
        return True

    def take(self) -> dict[str, set[int] | None]:
        pending, self._pending = self._pending, {}
        self._woken.clear()
        return pending

    def wake(self) -> None:
        """Wake the waiting task without a change (it is asked to stop, say)."""
        self._woken.set()

    def close(self) -> None:
        for unsubscribe in self._unsubscribe:
            unsubscribe()
        self._unsubscribe = []


class RowFollowers:
    """Calls back whoever follows one row of a table (an open socket, its rover or its run's
    mission) when a change may have changed that row: one subscription per table on the bus,
    each frame parsed once, whatever the number of followers.

    Callbacks must not block, and may be called from a worker thread."""

    def __init__(self, bus: Bus, tables: Iterable[str]) -> None:
        self._followers: dict[str, dict[int, list[Callable[[], None]]]] = {}
        self._unsubscribe: list[Callable[[], None]] = []
        for table in sorted(set(tables)):
            self._followers[table] = {}
            self._unsubscribe.append(bus.subscribe(channel_of(table), self._on_frame))

    def follow(self, table: str, row_id: int, callback: Callable[[], None]) -> Callable[[], None]:
        """Calls `callback()` on each change that may have changed row `row_id` of `table`;
        returns the function that stops."""
        by_row = self._followers[table]  # KeyError: a table this object does not follow
        # copy on write: a callback may stop following while a change is being told
        by_row[row_id] = [*by_row.get(row_id, ()), callback]

        def stop() -> None:
            left = [each for each in by_row.get(row_id, ()) if each is not callback]
            if left:
                by_row[row_id] = left
            else:
                by_row.pop(row_id, None)

        return stop

    def followers(self, table: str) -> int:
        return sum(len(callbacks) for callbacks in self._followers.get(table, {}).values())

    def _on_frame(self, frame: str, _thin: bool) -> None:
        try:
            change = Change.parse(frame)
        except ValueError:
            log.warning("ignored a malformed change frame: %.200s", frame)
            return
        by_row = self._followers.get(change.table)
        if not by_row:
            return
        if change.ids is None:
            told = [callback for callbacks in list(by_row.values()) for callback in callbacks]
        else:
            told = [callback for row_id in change.ids for callback in by_row.get(row_id, ())]
        for callback in told:
            try:
                callback()
            except Exception:  # one follower's fault must not keep the change from the others
                log.exception("a follower of %s failed", change.table)

    def close(self) -> None:
        for unsubscribe in self._unsubscribe:
            unsubscribe()
        self._unsubscribe = []
