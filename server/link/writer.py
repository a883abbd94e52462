"""Group commit: many message rows and status changes per transaction, each awaited until durable.

Callers get a future that completes once the transaction holding their write has committed,
so a message is acknowledged only after it is stored. One task drains the queues: each line
(a run's uplink or downlink) has its own, committed in the order its writes were submitted,
and a group takes at most `per_line` writes of one line, the lines in turn. So a flood on one
run's line (a rover's events, a person's ten sockets) fills at most that share of a group:
another run's command waits for one such group at most, not for the flood's backlog. A line
whose writes are the only ones waiting takes a larger share (`per_line_alone`): fewer
commits, each a fsync that another line's write arriving meanwhile would wait for.

Status changes (`mark`: delivered, late, expired) may wait (`marks_wait_s`): nobody awaits
them, so they start no commit of their own but go in the next group another write starts,
or after `marks_wait_s` at the latest. A student driving at 40 commands a second made two
commits a round trip (the command, then its "delivered"), and each was a fsync the next
command, or another run's, could find in progress and wait for; their marks now ride in the
next command's commit. What this gives up: a command delivered less than `marks_wait_s`
before a kill -9 is still `queued` in the table and is delivered again after the restart,
under the same id (the rover executes an id at most once), as one delivered a fsync before
the kill always was. A stock rosbridge client does not de-dupe ids, so what it would run
twice (a script, a service call: `topics.run_again_if_repeated`) is marked at once, in a
commit of its own (`mark(..., may_wait=False)`); what still rides is the velocity
setpoints (one got twice sets the same velocity again, for the rover's command timeout) and
the rover's events (a viewer shows an event again). Scripts and calls are a few a minute:
the round trip's one commit is the /cmd_vel stream's.
"""

from __future__ import annotations

import asyncio
import contextlib
import datetime as dt
import enum
import functools
import logging
from collections import deque
from collections.abc import Callable, Hashable
from dataclasses import dataclass, field
from typing import Any

from sqlalchemy import Boolean, Enum, Table, and_, bindparam, insert, update
from sqlalchemy.ext.asyncio import AsyncEngine

from server.core.database import UTCDateTime
from server.link.models import LinkMessage

log = logging.getLogger(__name__)
TABLE: Table = LinkMessage.__table__  # type: ignore[assignment]

_MARK = (
    update(TABLE)
    .where(
        and_(
            TABLE.c.run_id == bindparam("b_run_id"),
            TABLE.c.direction == bindparam("b_direction"),
            TABLE.c.seq == bindparam("b_seq"),
        )
    )
    .values(
        status=bindparam("b_status"),
        delivered_at=bindparam("b_delivered_at"),
        note=bindparam("b_note"),
    )
)


COLUMNS = (
    "run_id",
    "direction",
    "seq",
    "op",
    "topic",
    "priority",
    "client_id",
    "user_id",
    "payload",
    "size_bytes",
    "status",
    "bypass",
    "sent_at",
    "departed_at",
    "due_at",
    "busy_until",
    "expires_at",
    "delivered_at",
    "note",
)
# SQLite: plain DBAPI statements, parameters converted here (the ORM's per-value bind
# processing cost more than the commit itself at a thousand rows a second). Rows go in
# statements of many rows each, on the event loop: an `executemany` runs on the writer's
# thread, which takes the GIL back after every row's step, and while a flood keeps the loop
# busy each take waits out the switch interval (5 ms): 60 rows waited 300 ms for the GIL,
# not for SQLite. A statement of 64 rows (1216 parameters: SQLite allows 32766) is about a
# millisecond on the loop; the loop runs others between two of them.
ROWS_A_STATEMENT = 64
_ROW = f"({', '.join('?' * len(COLUMNS))})"


@functools.lru_cache(maxsize=ROWS_A_STATEMENT)
def _sqlite_insert(rows: int) -> str:
    return f"INSERT INTO link_messages ({', '.join(COLUMNS)}) VALUES {', '.join([_ROW] * rows)}"


# a group's status changes in statements of many rows each, as its inserts: each row's new
# status, time and note beside its key, in a VALUES list the UPDATE joins on the unique key
# (run_id, direction, seq). One statement a change cost a statement's overhead on the loop
# per change: a run that ended with 500 commands queued made 500 UPDATEs
_MARK_ROW = "(?, ?, ?, ?, ?, ?)"  # (as `_sqlite_mark_params`)


@functools.lru_cache(maxsize=ROWS_A_STATEMENT)
def _sqlite_marks(rows: int) -> str:
    return (
        "UPDATE link_messages SET status = m.column1, delivered_at = m.column2, "
        f"note = m.column3 FROM (VALUES {', '.join([_MARK_ROW] * rows)}) AS m "
        "WHERE link_messages.run_id = m.column4 AND link_messages.direction = m.column5 "
        "AND link_messages.seq = m.column6"
    )


def _last_change_of_each_row(marks: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Of several changes of one row, the last (what changing them in turn would leave): an
    UPDATE ... FROM sets a row once, from whichever of its matches it takes."""
    last = {(c["b_run_id"], c["b_direction"], c["b_seq"]): c for c in marks}
    return list(last.values()) if len(last) < len(marks) else marks


def _sqlite_time(value: dt.datetime) -> str:
    """A UTC datetime as SQLAlchemy stores it in SQLite: naive ISO text with microseconds
    (isoformat writes it several times faster than strftime)."""
    return value.astimezone(dt.UTC).replace(tzinfo=None).isoformat(" ", "microseconds")


def _sqlite_value(value: Any) -> Any:
    """What SQLAlchemy would store: UTC datetimes as naive ISO text, enums by name."""
    if isinstance(value, dt.datetime):
        return _sqlite_time(value)
    if isinstance(value, enum.Enum):
        return value.name
    if isinstance(value, bool):
        return int(value)
    return value


def _enum_name(value: enum.Enum) -> str:
    return value.name


def _conversion(column: str) -> Callable[[Any], Any] | None:
    """How a value of `column` is stored, from its type in the table: enums by name, flags
    as 0/1, times as `_sqlite_time`; None for what SQLite takes as it is."""
    column_type = TABLE.c[column].type
    if isinstance(column_type, UTCDateTime):
        return _sqlite_time
    if isinstance(column_type, Enum):
        return _enum_name
    if isinstance(column_type, Boolean):
        return int
    return None


# each column's conversion, read from the table once (no type tests a value): a 64-row
# statement is built on the event loop, between other sockets' frames
_INSERT_CONVERSIONS = tuple((column, _conversion(column)) for column in COLUMNS)


def _sqlite_insert_params(row: dict[str, Any], into: list[Any]) -> None:
    """Append the row's values, in `COLUMNS` order, as `_sqlite_value` gives them."""
    for column, convert in _INSERT_CONVERSIONS:
        value = row[column]
        into.append(value if convert is None or value is None else convert(value))


def _sqlite_mark_params(change: dict[str, Any]) -> tuple[Any, ...]:
    return (
        change["b_status"],
        _sqlite_value(change["b_delivered_at"]),
        change["b_note"],
        change["b_run_id"],
        change["b_direction"],
        change["b_seq"],
    )


# a group's share of one line's writes: far above what any line's limits let it send (a
# group commits in milliseconds), yet a small part of a group
PER_LINE = 32
# ... and of a line whose writes are the only ones waiting: two statements' worth. A burst of
# one line (a person's 200 commands, a rover's 200 events) goes in two or three commits, not
# seven: each commit is a fsync, and a write of another line that comes meanwhile waits for
# the one in progress (one fsync, whatever its rows) before its own
PER_LINE_ALONE = 2 * ROWS_A_STATEMENT
# how long a status change may wait for another write's commit (see the module docstring):
# far above a driving student's 25 ms between commands, well under what a person watching a
# message's status would notice
MARKS_WAIT_S = 0.2


@dataclass
class _Write:
    inserts: list[dict[str, Any]] = field(default_factory=list)
    marks: list[dict[str, Any]] = field(default_factory=list)
    future: asyncio.Future[None] | None = None
    line: Hashable = None  # (run_id, direction); what commits in order with it
    waits: bool = False  # starts no commit (a status change, see `marks_wait_s`)


class GroupWriter:
    """`insert(row)` and `mark(...)` return futures resolved after the commit that holds them."""

    def __init__(
        self,
        engine: AsyncEngine,
        max_batch: int = 1000,
        per_line: int = PER_LINE,
        marks_wait_s: float = 0.0,
    ) -> None:
        self.engine = engine
        self._sqlite = engine.dialect.name == "sqlite"
        self.max_batch = max_batch
        self.per_line = max(1, min(per_line, max_batch))
        self.per_line_alone = max(self.per_line, min(PER_LINE_ALONE, max_batch))
        # each line's writes in order; the lines in the order they are next served
        self._lines: dict[Hashable, deque[_Write]] = {}
        self._wake = asyncio.Event()
        self._task: asyncio.Task[None] | None = None
        self.marks_wait_s = marks_wait_s
        # writes queued that start a commit, and those that wait for one (and whether the
        # oldest of them has waited `marks_wait_s`)
        self._starting = 0
        self._waiting = 0
        self._waited = False
        self._wait_timer: asyncio.TimerHandle | None = None
        self.batches = 0
        self.rows = 0

    def start(self) -> None:
        self._task = asyncio.create_task(self._run(), name="link-group-writer")

    async def stop(self) -> None:
        """Commits what is queued, then ends the task."""
        if self._task is None:
            return
        while self._lines:  # what is queued is committed first
            await self._submit(_Write(line=("stop",)))
        self._task.cancel()
        with contextlib.suppress(asyncio.CancelledError):
            await self._task
        self._task = None

    def insert(self, row: dict[str, Any]) -> asyncio.Future[None]:
        return self._submit(_Write(inserts=[row], line=(row["run_id"], row["direction"])))

    def mark(
        self,
        run_id: int,
        direction: str,
        seq: int,
        status: str,
        delivered_at: Any,
        note: str = "",
        may_wait: bool = True,
    ) -> asyncio.Future[None]:
        """A status change; unless `may_wait` is false, it starts no commit of its own but
        rides in the next (see the module docstring)."""
        change = {
            "b_run_id": run_id,
            "b_direction": direction,
            "b_seq": seq,
            "b_status": status,
            "b_delivered_at": delivered_at,
            "b_note": note,
        }
        waits = may_wait and self.marks_wait_s > 0
        return self._submit(_Write(marks=[change], line=(run_id, direction), waits=waits))

    def _submit(self, write: _Write) -> asyncio.Future[None]:
        loop = asyncio.get_running_loop()
        write.future = loop.create_future()
        queue = self._lines.get(write.line)
        if queue is None:
            queue = self._lines[write.line] = deque()
        queue.append(write)
        if not write.waits:
            self._starting += 1
            self._wake.set()
            return write.future
        self._waiting += 1
        if self._wait_timer is None and not self._waited:
            self._wait_timer = loop.call_later(self.marks_wait_s, self._waited_out)
        return write.future

    def _waited_out(self) -> None:
        self._wait_timer = None
        self._waited = True
        self._wake.set()

    def _took(self, write: _Write) -> None:
        if not write.waits:
            self._starting -= 1
            return
        self._waiting -= 1
        if self._waiting == 0:  # every waiting write is in a group: none waits any more
            self._waited = False
            if self._wait_timer is not None:
                self._wait_timer.cancel()
                self._wait_timer = None

    def _due(self) -> bool:
        """Whether a group should be committed now."""
        return self._starting > 0 or (self._waited and self._waiting > 0)

    def _next_group(self) -> list[_Write]:
        """Up to `per_line` writes of each line, the lines in turn, up to `max_batch` (a line
        alone, up to `per_line_alone`). A line with writes left goes to the back: the next
        group serves the others first."""
        batch: list[_Write] = []
        share = self.per_line_alone if len(self._lines) == 1 else self.per_line
        for line in list(self._lines):
            if len(batch) >= self.max_batch:
                break
            queue = self._lines.pop(line)
            for _ in range(min(share, self.max_batch - len(batch), len(queue))):
                write = queue.popleft()
                self._took(write)
                batch.append(write)
            if queue:
                self._lines[line] = queue  # to the back
        return batch

    async def _run(self) -> None:
        while True:
            if not self._lines or not self._due():
                self._wake.clear()
                await self._wake.wait()
                continue
            batch = self._next_group()
            try:
                await self._commit(batch)
            except Exception as exc:  # report to every waiter; the writer itself lives on
                log.exception("link group commit failed")
                for write in batch:
                    if write.future is not None and not write.future.done():
                        write.future.set_exception(exc)
                continue
            for write in batch:
                if write.future is not None and not write.future.done():
                    write.future.set_result(None)

    async def _commit(self, batch: list[_Write]) -> None:
        inserts = [row for write in batch for row in write.inserts]
        marks = [change for write in batch for change in write.marks]
        async with self.engine.begin() as conn:
            # inserts first: a row is marked in the same batch as it is stored, never before
            if self._sqlite:
                for start in range(0, len(inserts), ROWS_A_STATEMENT):
                    if start:
                        await asyncio.sleep(0)
                    chunk = inserts[start : start + ROWS_A_STATEMENT]
                    params: list[Any] = []
                    for row in chunk:
                        _sqlite_insert_params(row, params)
                    await conn.exec_driver_sql(_sqlite_insert(len(chunk)), tuple(params))
                # many rows a statement (a later change of a row wins)
                changes = _last_change_of_each_row(marks)
                for start in range(0, len(changes), ROWS_A_STATEMENT):
                    if start:
                        await asyncio.sleep(0)
                    chunk = changes[start : start + ROWS_A_STATEMENT]
                    params = [value for change in chunk for value in _sqlite_mark_params(change)]
                    await conn.exec_driver_sql(_sqlite_marks(len(chunk)), tuple(params))
            else:
                if inserts:
                    await conn.execute(insert(TABLE), inserts)
                if marks:
                    await conn.execute(_MARK, marks)
        self.batches += 1
        self.rows += len(inserts) + len(marks)
