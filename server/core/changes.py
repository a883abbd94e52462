"""Which tables this process's commits changed, so that a cached read knows when it is stale.

A logical clock ticks on every commit that changed anything; each table remembers the tick
of its latest change. A reader takes `mark()` when its transaction begins (every commit it
cannot see comes after that) and later asks `changed_since(tables, mark)`.

Changes are collected per session: objects flushed (new, changed, deleted) and ORM-enabled
`insert`/`update`/`delete` statements name their tables, and a table whose rows the database
itself deletes or nulls through a foreign key (`ondelete`) counts as changed with the table
it points at. They are recorded once the commit has succeeded (`Database.transaction`).
Writes outside a session (the link's group writer, to its own message table) and writes by
other processes are not seen here: caches also expire by time.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from functools import cache
from typing import Any, Generic, TypeVar

from sqlalchemy import MetaData, event, inspect
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm import ORMExecuteState, Session, UOWTransaction

K = TypeVar("K")

CHANGES_KEY = "marsyard.changes"  # Session.info: the TableChanges of the session's database
CHANGED_KEY = "marsyard.changed_tables"  # Session.info: tables changed in this transaction
MARK_KEY = "marsyard.begin_mark"  # Session.info: TableChanges.mark() as the transaction began
ROWS_KEY = "marsyard.changed_rows"  # Session.info: the ChangedRows flushed in this transaction
WROTE_KEY = "marsyard.wrote"  # Session.info: a statement other than a SELECT ran


@dataclass(frozen=True, slots=True)
class ChangedRow:
    """One object a flush wrote: `new`, `deleted`, or changed in the attributes `keys`."""

    row: object
    keys: frozenset[str] = frozenset()
    new: bool = False
    deleted: bool = False


class ChangeClock(Generic[K]):
    """A logical clock that ticks on every change, and the tick of each key's latest change:
    a reader takes `mark()` before it reads, and `changed_since(keys, mark)` later tells it
    whether what it read may be out of date."""

    def __init__(self) -> None:
        self._clock = 0
        self._changed_at: dict[K, int] = {}

    def mark(self) -> int:
        return self._clock

    def version(self, keys: Iterable[K]) -> int:
        """The tick of the latest change to any of `keys` (0: none seen)."""
        changed_at = self._changed_at
        return max((changed_at.get(key, 0) for key in keys), default=0)

    def changed_since(self, keys: Iterable[K], mark: int) -> bool:
        changed_at = self._changed_at
        return any(changed_at.get(key, 0) > mark for key in keys)

    def record(self, keys: Iterable[K]) -> None:
        """One tick for all of `keys` (none: no tick)."""
        keys = list(keys)
        if keys:
            self._clock += 1
            for key in keys:
                self._changed_at[key] = self._clock


class TableChanges(ChangeClock[str]):
    """The change clock of one database's tables (see the module)."""


@cache
def _dependents(metadata: MetaData, _tables: int) -> dict[str, frozenset[str]]:
    """For each table, the tables the database changes when its rows go (`ondelete`),
    transitively. (`_tables`, the number of tables, is there to recompute once more are
    defined.)"""
    direct: dict[str, set[str]] = {name: set() for name in metadata.tables}
    for table in metadata.tables.values():
        for key in table.foreign_keys:
            if key.ondelete:
                direct[key.column.table.name].add(table.name)
    closed: dict[str, frozenset[str]] = {}
    for name in direct:
        seen, todo = {name}, [name]
        while todo:
            for child in direct[todo.pop()]:
                if child not in seen:
                    seen.add(child)
                    todo.append(child)
        closed[name] = frozenset(seen)
    return closed


def _note(session: Session, metadata: MetaData, tables: Iterable[str]) -> None:
    changed: set[str] = session.info.setdefault(CHANGED_KEY, set())
    dependents = _dependents(metadata, len(metadata.tables))
    for table in tables:
        changed |= dependents.get(table, frozenset({table}))


class ChangeTrackingSession(Session):
    """The sessions of a `Database`: they note the tables they change (see the module)."""


@event.listens_for(ChangeTrackingSession, "after_begin")
def _on_begin(session: Session, _transaction: Any, _connection: Any) -> None:
    changes: TableChanges | None = session.info.get(CHANGES_KEY)
    if changes is not None:
        session.info[MARK_KEY] = changes.mark()


@event.listens_for(ChangeTrackingSession, "after_flush")
def _on_flush(session: Session, _flush: UOWTransaction) -> None:
    rows: list[ChangedRow] = session.info.setdefault(ROWS_KEY, [])
    for row in (*session.new, *session.dirty, *session.deleted):
        state = inspect(row)
        mapper = state.mapper
        _note(session, mapper.local_table.metadata, (table.name for table in mapper.tables))
        if row in session.deleted:
            rows.append(ChangedRow(row, deleted=True))
        elif row in session.new:
            rows.append(ChangedRow(row, new=True))
        else:
            changed = (attr.key for attr in state.attrs if attr.history.has_changes())
            rows.append(ChangedRow(row, frozenset(changed)))


@event.listens_for(ChangeTrackingSession, "do_orm_execute")
def _on_execute(state: ORMExecuteState) -> None:
    if not state.is_select:  # plain SQL too: whatever is not a SELECT may have written
        state.session.info[WROTE_KEY] = True
    if state.is_insert or state.is_update or state.is_delete:
        table = state.statement.table  # type: ignore[attr-defined]
        _note(state.session, table.metadata, [table.name])


def take_changed(session: Session) -> set[str]:
    """The tables changed in `session`'s transaction, forgotten by it (commit or rollback),
    with its rows (`take_rows`)."""
    changed: set[str] = session.info.pop(CHANGED_KEY, set())
    session.info.pop(MARK_KEY, None)
    session.info.pop(WROTE_KEY, None)
    return changed


def wrote(session: Session | AsyncSession) -> bool:
    """Whether `session`'s transaction has written or has something to write: objects to
    flush, a flush, or a statement other than a SELECT through the session. (Its commit is
    then needed; one that only read may end by closing.)"""
    info = session.info
    return bool(
        WROTE_KEY in info
        or ROWS_KEY in info
        or CHANGED_KEY in info
        or session.new
        or session.dirty
        or session.deleted
    )


def take_rows(session: Session) -> list[ChangedRow]:
    """The rows flushed in `session`'s transaction, forgotten by it (commit or rollback)."""
    rows: list[ChangedRow] = session.info.pop(ROWS_KEY, [])
    return rows


def changed_in(session: Session) -> set[str]:
    """The tables `session`'s transaction has changed so far."""
    changed: set[str] = session.info.get(CHANGED_KEY, set())
    return changed


def begin_mark(session: Session) -> int | None:
    """`TableChanges.mark()` as `session`'s transaction began; None before it has begun."""
    mark: int | None = session.info.get(MARK_KEY)
    return mark
