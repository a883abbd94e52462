"""What a unit of work changed, collected once per session: one set of session hooks.

Per session, as its transaction goes (`Collected`, in `Session.info`): the tables it wrote,
the objects it flushed (`ChangedRow`: new, changed in some attributes, deleted, with their
primary keys), the tables written by ORM-enabled `insert`/`update`/`delete` statements (rows
unknown), and whether any statement other than a SELECT ran (`wrote`). A table whose rows the
database itself deletes or nulls through a foreign key (`ondelete`) counts as changed with
the table it points at. Once the commit has succeeded, `Database.transaction` takes it
(`take`) and tells: its logical clock (`TableChanges`: a cached read knows it is stale), its
commit listeners (the rows: revocations), and the change feed (`server.core.change_events`:
the changed ids of watched tables, on the bus). A rollback forgets it.

A logical clock ticks on every commit that changed anything; each table remembers the tick
of its latest change. A reader takes `mark()` when its transaction begins (every commit it
cannot see comes after that) and later asks `changed_since(tables, mark)`.

Writes outside a session (the link's group writer, to its own message table) and writes by
other processes are not seen here: caches also expire by time.
"""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field
from functools import cache
from typing import Any, Generic, Protocol, TypeVar

from sqlalchemy import MetaData, Table, event, inspect
from sqlalchemy.ext.asyncio import AsyncSession
from sqlalchemy.orm import ORMExecuteState, Session, UOWTransaction

K = TypeVar("K")

CHANGES_KEY = "marsyard.changes"  # Session.info: the TableChanges of the session's database
COLLECTED_KEY = "marsyard.collected"  # Session.info: the Collected of this transaction


@dataclass(frozen=True, slots=True)
class ChangedRow:
    """One object a flush wrote: `new`, `deleted`, or changed in the attributes `keys`; of
    `table`, with primary key `identity` (None: not known). `row` is None for a row written
    by a statement below the ORM (`note_write`)."""

    row: object
    keys: frozenset[str] = frozenset()
    new: bool = False
    deleted: bool = False
    table: str = ""
    identity: tuple[Any, ...] | None = None


@dataclass(slots=True)
class Collected:
    """What one transaction of a session has changed so far (see the module)."""

    mark: int | None = None  # TableChanges.mark() as the transaction began
    tables: set[str] = field(default_factory=set)
    rows: list[ChangedRow] = field(default_factory=list)
    by_statement: set[str] = field(default_factory=set)  # tables written, rows unknown
    wrote: bool = False  # a statement other than a SELECT ran

    def ids(self, tables: Iterable[str]) -> dict[str, frozenset[int] | None]:
        """Of `tables`, those changed, each with the ids of its rows changed (None: some
        rows, unknown which: a statement, or a key that is not one integer)."""
        wanted = set(tables) & (self.by_statement | {row.table for row in self.rows})
        ids: dict[str, set[int] | None] = {table: set() for table in wanted}
        for table in wanted & self.by_statement:
            ids[table] = None
        for row in self.rows:
            known = ids.get(row.table)
            if known is None:
                continue
            key = row.identity
            if key is not None and len(key) == 1 and isinstance(key[0], int):
                known.add(key[0])
            else:
                ids[row.table] = None
        return {table: None if each is None else frozenset(each) for table, each in ids.items()}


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


class HasInfo(Protocol):
    """What a transaction's changes are collected in: a session's `info`, or that of a
    unit of work that has made no ORM session (`server.core.unit_of_work.Unit`)."""

    @property
    def info(self) -> dict[Any, Any]: ...


def _collected(session: HasInfo) -> Collected:
    collected: Collected | None = session.info.get(COLLECTED_KEY)
    if collected is None:
        collected = session.info[COLLECTED_KEY] = Collected()
    return collected


def _note(collected: Collected, metadata: MetaData, tables: Iterable[str]) -> None:
    dependents = _dependents(metadata, len(metadata.tables))
    for table in tables:
        collected.tables |= dependents.get(table, frozenset({table}))


class ChangeTrackingSession(Session):
    """The sessions of a `Database`: they collect what they change (see the module)."""


def note_begin(session: HasInfo) -> None:
    """`session`'s database transaction began: its mark is taken (once a transaction: the
    ORM's own transaction may begin later, on the connection of one that began below it,
    as a `Database`'s unit of work does, and its mark is the earlier one)."""
    changes: TableChanges | None = session.info.get(CHANGES_KEY)
    if changes is not None:
        collected = _collected(session)
        if collected.mark is None:
            collected.mark = changes.mark()


@event.listens_for(ChangeTrackingSession, "after_begin")
def _on_begin(session: Session, _transaction: Any, _connection: Any) -> None:
    note_begin(session)


@event.listens_for(ChangeTrackingSession, "after_flush")
def _on_flush(session: Session, _flush: UOWTransaction) -> None:
    collected = _collected(session)
    rows = collected.rows
    for row in (*session.new, *session.dirty, *session.deleted):
        state = inspect(row)
        mapper = state.mapper
        _note(collected, mapper.local_table.metadata, (table.name for table in mapper.tables))
        table = mapper.local_table.name
        identity = tuple(mapper.primary_key_from_instance(row))
        if row in session.deleted:
            rows.append(ChangedRow(row, deleted=True, table=table, identity=identity))
        elif row in session.new:
            rows.append(ChangedRow(row, new=True, table=table, identity=identity))
        else:
            changed = frozenset(attr.key for attr in state.attrs if attr.history.has_changes())
            rows.append(ChangedRow(row, changed, table=table, identity=identity))


@event.listens_for(ChangeTrackingSession, "do_orm_execute")
def _on_execute(state: ORMExecuteState) -> None:
    if state.is_select:
        return
    collected = _collected(state.session)
    collected.wrote = True  # plain SQL too: whatever is not a SELECT may have written
    if state.is_insert or state.is_update or state.is_delete:
        table = state.statement.table  # type: ignore[attr-defined]
        _note(collected, table.metadata, [table.name])
        collected.by_statement.add(table.name)


def note_write(
    session: HasInfo,
    table: Table,
    ids: Iterable[Any] | None = None,
    *,
    new: bool = False,
    keys: Iterable[str] = (),
) -> None:
    """A statement run below the ORM (on the connection of `session`, or of a unit of work
    that made none, which the hooks above do not see) wrote `table`: noted as they would
    have noted it. `ids`: the primary keys of the rows written (a key of one column), each
    `new` or changed in `keys`; None: rows unknown, as an ORM `insert`/`update`/`delete`
    statement. (A write's own statement costs a third of the ORM's flush of the same row,
    or of its ORM-enabled statement.)"""
    collected = _collected(session)
    collected.wrote = True
    _note(collected, table.metadata, [table.name])
    if ids is None:
        collected.by_statement.add(table.name)
        return
    changed = frozenset(keys)
    for key in ids:
        collected.rows.append(ChangedRow(None, changed, new=new, table=table.name, identity=(key,)))


def take(session: HasInfo) -> Collected:
    """What `session`'s transaction changed, forgotten by it (after its commit or rollback)."""
    collected: Collected | None = session.info.pop(COLLECTED_KEY, None)
    return collected if collected is not None else Collected()


def wrote(session: Session | AsyncSession | HasInfo) -> bool:
    """Whether `session`'s transaction has written or has something to write: objects to
    flush (a session's), a flush, or a statement other than a SELECT. (Its commit is then
    needed; one that only read may end by closing.)"""
    collected: Collected | None = session.info.get(COLLECTED_KEY)
    if collected is not None and (collected.wrote or collected.rows or collected.tables):
        return True
    if isinstance(session, Session | AsyncSession):
        return bool(session.new or session.dirty or session.deleted)
    return False


def changed_in(session: Session) -> set[str]:
    """The tables `session`'s transaction has changed so far."""
    collected: Collected | None = session.info.get(COLLECTED_KEY)
    return set() if collected is None else collected.tables


def begin_mark(session: Session) -> int | None:
    """`TableChanges.mark()` as `session`'s transaction began; None before it has begun."""
    collected: Collected | None = session.info.get(COLLECTED_KEY)
    return None if collected is None else collected.mark
