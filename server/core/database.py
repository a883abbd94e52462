"""The database: typed declarative base and column types, the async engine, and the app's
`Database`, whose units of work (`server.core.unit_of_work`) it commits or rolls back.

SQLite (WAL) is the embedded default; PostgreSQL works by URL. One owner per session: the
request dependency commits or rolls back; services only flush.
"""

from __future__ import annotations

import asyncio
import datetime as dt
from collections.abc import Callable
from typing import Any, Literal

import orjson
from sqlalchemy import DateTime, MetaData, event, make_url
from sqlalchemy.engine import Dialect
from sqlalchemy.engine.processors import str_to_datetime
from sqlalchemy.ext.asyncio import (
    AsyncEngine,
    AsyncSession,
    create_async_engine,
)
from sqlalchemy.orm import DeclarativeBase
from sqlalchemy.types import TypeDecorator

from server.core import sqlite_driver as sqlite_driver_module
from server.core.changes import (
    ChangedRow,
    Collected,
    TableChanges,
    take,
)
from server.core.errors import AppError
from server.core.unit_of_work import (
    AFTER_COMMIT,
    Unit,
    UnitOfWork,
    UnitSession,
    has_written,
    orm_of,
    rollback_unit,
    run_sync,
    unit_of,
)

NAMING_CONVENTION = {
    "ix": "ix_%(column_0_label)s",
    "uq": "uq_%(table_name)s_%(column_0_name)s",
    "ck": "ck_%(table_name)s_%(constraint_name)s",
    "fk": "fk_%(table_name)s_%(column_0_name)s_%(referred_table_name)s",
    "pk": "pk_%(table_name)s",
}


class Base(DeclarativeBase):
    metadata = MetaData(naming_convention=NAMING_CONVENTION)


class UTCDateTime(TypeDecorator[dt.datetime]):
    """Timezone-aware UTC datetimes on every backend (SQLite stores naive values)."""

    impl = DateTime(timezone=True)
    cache_ok = True
    naive_for_pages = False  # (`PageDateTime`)

    def process_bind_param(self, value: dt.datetime | None, dialect: Dialect) -> Any:
        if value is None:
            return None
        if value.tzinfo is None:
            raise ValueError("naive datetime given to a UTCDateTime column")
        return value.astimezone(dt.UTC)

    def process_result_value(self, value: Any, dialect: Dialect) -> dt.datetime | None:
        if value is None:
            return None
        if value.tzinfo is None:
            return value.replace(tzinfo=dt.UTC)
        return value.astimezone(dt.UTC)

    def result_processor(
        self, dialect: Dialect, coltype: Any
    ) -> Callable[[Any], dt.datetime | None]:
        """`process_result_value` after the dialect's own parsing, as one function (the
        decorator's would be two calls more a value, on every datetime of every row)."""
        parse = self.impl_instance.result_processor(dialect, coltype)
        utc = dt.UTC

        def process(value: Any) -> dt.datetime | None:
            if parse is not None:
                value = parse(value)
            if value is None:
                return None
            if value.tzinfo is None:
                return value.replace(tzinfo=utc)
            return value.astimezone(utc)

        if parse is not str_to_datetime:
            return process
        from_iso = dt.datetime.fromisoformat

        def process_sqlite_text(value: Any) -> dt.datetime | None:
            # the text SQLite keeps (naive, as SQLAlchemy writes it: "YYYY-MM-DD
            # HH:MM:SS.ffffff") read as UTC in one parse: `replace(tzinfo=...)` costs five
            # times the parse, on every datetime read. A text with an offset of its own does
            # not parse with a second one, and a date alone parses naive (the "+" taken for
            # where its time starts): both go the general way, as does any other value. (No
            # check of the text's shape first: it cost three times the parse.)
            if type(value) is str:
                try:
                    parsed = from_iso(value + "+00:00")
                except ValueError:
                    pass
                else:
                    if parsed.tzinfo is not None:
                        return parsed
            elif value is None:  # (a NULL, as often as not: an end not yet come)
                return None
            return process(value)

        if not self.naive_for_pages:
            return process_sqlite_text

        def naive_for_page(value: Any) -> dt.datetime | None:
            # a text without an offset (as SQLAlchemy writes them) read as the naive datetime
            # it is, which a page writes as UTC (`PlainPage`: orjson's OPT_NAIVE_UTC): one
            # parse, no offset made, and none for orjson to ask of the datetime it writes
            # (together twice this). A text with an offset, or any other value, as
            # `process_sqlite_text` reads it (an aware datetime in UTC, or None)
            if type(value) is str:
                try:
                    parsed = from_iso(value)
                except ValueError:
                    pass
                else:
                    if parsed.tzinfo is None:
                        return parsed
            elif value is None:
                return None
            return process_sqlite_text(value)

        return naive_for_page


class PageDateTime(UTCDateTime):
    """A `UTCDateTime` column read for a page of JSON (`pagination.page_datetime`): on
    SQLite, the stored text without an offset comes as a naive datetime, in UTC, which
    `PlainPage` writes as UTC; anything else as `UTCDateTime` reads it. For pages alone: a
    naive datetime elsewhere is a mistake (`UTCDateTime` refuses one)."""

    cache_ok = True
    naive_for_pages = True


def utcnow() -> dt.datetime:
    return dt.datetime.now(dt.UTC)


SQLITE_BUSY_TIMEOUT_MS = 5000


def _configure_sqlite(engine: AsyncEngine, synchronous: str) -> None:
    @event.listens_for(engine.sync_engine, "connect")
    def _on_connect(dbapi_connection: Any, _record: Any) -> None:
        cursor = dbapi_connection.cursor()
        cursor.execute("PRAGMA journal_mode=WAL")
        cursor.execute(f"PRAGMA synchronous={synchronous}")
        cursor.execute("PRAGMA foreign_keys=ON")
        cursor.execute(f"PRAGMA busy_timeout={SQLITE_BUSY_TIMEOUT_MS}")
        cursor.close()


def _json_dumps(value: Any) -> str:
    return orjson.dumps(value).decode()


SqliteDriver = Literal["inline", "aiosqlite"]
SQLITE_POOL_SIZE = 32
SQLITE_POOL_MAX = 256


def make_engine(
    url: str,
    *,
    sqlite_synchronous: str = "FULL",
    sqlite_driver: SqliteDriver = "inline",
    echo: bool = False,
) -> AsyncEngine:
    """The async engine for `url`. SQLite goes through `server.core.sqlite_driver` (reads on
    the event loop, no thread hand-off), or with `sqlite_driver="aiosqlite"` through aiosqlite
    itself (a hand-off on every call: bench/db_paths.py compares the two)."""
    is_sqlite = url.startswith("sqlite")
    # JSON columns through orjson: several times faster than json, on every mission row
    kwargs: dict[str, Any] = {
        "echo": echo,
        "json_serializer": _json_dumps,
        "json_deserializer": orjson.loads,
    }
    database = make_url(url).database
    if not is_sqlite:
        kwargs["pool_pre_ping"] = True
    elif database and database != ":memory:":  # (in memory: one connection, shared)
        # a request holds its connection from its credential to its commit, and some take a
        # second for a unit of work of their own (the link's hub): a pool of 5 + 10 ran dry
        # at 50 concurrent writes and every request waited on it. A SQLite connection costs a
        # file handle (and, used for a write, a thread), so many are kept and more allowed
        kwargs["pool_size"] = SQLITE_POOL_SIZE
        kwargs["max_overflow"] = SQLITE_POOL_MAX - SQLITE_POOL_SIZE
        if sqlite_driver == "inline":  # (its idle connections handed out for less)
            kwargs["poolclass"] = sqlite_driver_module.Pool
    writer = None
    if is_sqlite and sqlite_driver == "inline":
        kwargs["async_creator"], writer = sqlite_driver_module.connector(
            database or ":memory:",
            uri=make_url(url).query.get("uri") == "true",
            busy_timeout_s=SQLITE_BUSY_TIMEOUT_MS / 1000,
            synchronous=sqlite_synchronous,
        )
        kwargs["module"] = sqlite_driver_module.dbapi()
    engine = create_async_engine(url, **kwargs)
    if writer is not None:  # closed with the engine's pool: `dispose_engine`
        sqlite_driver_module.register_writer(engine, writer)
    if is_sqlite:
        _configure_sqlite(engine, sqlite_synchronous)
    # (no listener of the engine's own events, such as `engine_disposed`: with one, every
    # connection dispatches each of a statement's events, a third of a small read's cost)
    return engine


async def dispose_engine(engine: AsyncEngine) -> None:
    """Close `engine`'s pool, and the writer of the inline SQLite driver with it."""
    await engine.dispose()
    writer = sqlite_driver_module.writer_of(engine)
    if writer is not None:
        writer.close_now()


CommitListener = Callable[[list[ChangedRow]], None]
ChangeListener = Callable[[Collected], None]


class Database:
    """The engine and the units of work of one app; built in the app's lifespan."""

    def __init__(self, url: str, *, sqlite_synchronous: str = "FULL") -> None:
        self.url = url
        self.engine = make_engine(url, sqlite_synchronous=sqlite_synchronous)
        self.changes = TableChanges()
        # (its module reads the change counters, a model: imported once the base is made)
        from server.core.read_cache import ReadCache

        self.cache = ReadCache()  # rows of this database, kept while they are current
        self._change_listeners: list[ChangeListener] = []
        self.closes_at_once = sqlite_driver_module.writer_of(self.engine) is not None

    def on_change(self, listener: ChangeListener) -> Callable[[], None]:
        """Calls `listener` with what every unit of work that changed something collected
        (`server.core.changes.Collected`), right after its commit and before its response:
        where a change is recorded, whichever path made it (a router, a service, the command
        line's own `Database`). Returns the function that stops."""
        self._change_listeners.append(listener)
        return lambda: self._change_listeners.remove(listener)

    def on_commit(self, listener: CommitListener) -> None:
        """Calls `listener` with the rows flushed by every unit of work that committed some
        (see `on_change`)."""

        def rows_of(collected: Collected) -> None:
            if collected.rows:
                listener(collected.rows)

        self.on_change(rows_of)

    async def _commit(self, session: AsyncSession) -> None:
        # a unit of work that only read has nothing to commit: it ends as it closes (its
        # connection rolled back as it goes back to the pool), which costs a read a third less
        unit, orm = unit_of(session), orm_of(session)
        if has_written(session):
            driver = self._driver_connection(unit, orm)
            if driver is None:
                await run_sync(unit.commit, orm)
            else:  # its writes are the driver's: committed there (see `_driver_connection`)
                await driver.commit()
        collected = take(unit)
        self.changes.record(collected.tables)
        if collected.tables or collected.rows:
            for listener in list(self._change_listeners):
                listener(collected)
        for callback in unit.info.pop(AFTER_COMMIT, ()):
            callback()

    def _driver_connection(self, unit: Unit, orm: UnitSession | None) -> Any:
        """The inline SQLite driver's connection (`sqlite_driver.Connection`) under the
        unit's, when its ORM session, if any, has nothing of its own left to flush: its
        commit is that connection's (the unit's savepoint released into the writer's group,
        then the group's COMMIT waited for). The ORM's commit of such a session does only
        that, below its own bookkeeping (a fifth of a small write's CPU); the session then
        closes as a read's does, its transaction ending with a rollback that has nothing left
        to undo. None: another driver, or objects to flush (the ORM commits)."""
        if not self.closes_at_once:
            return None
        if orm is not None and (orm.new or orm.dirty or orm.deleted):
            return None
        connection = unit.connection
        if connection is None or connection._transaction is None:
            return None
        transaction = None if orm is None else orm.get_transaction()  # (the ORM's, if begun)
        if transaction is not None and (transaction.nested or not transaction.is_active):
            return None
        return sqlite_driver_module.inline_connection_of(connection)

    def transaction(self) -> UnitOfWork:
        """A unit of work: commit on success, roll back on any error (`UnitOfWork`)."""
        return UnitOfWork(self)

    async def _end(self, session: AsyncSession, error: BaseException | None) -> None:
        """End `session`'s unit of work: committed if `error` is None, or an `AppError` that
        keeps its changes; rolled back otherwise, or if its commit fails. Then closed."""
        try:
            if error is None:
                try:
                    await self._commit(session)
                except BaseException as failed:
                    await self._failed(session, failed)
                    raise
            else:
                await self._failed(session, error)
        finally:
            await self._close(session)

    async def _failed(self, session: AsyncSession, error: BaseException) -> None:
        if isinstance(error, AppError) and error.keeps_changes:
            await self._commit(session)
        else:
            await rollback_unit(session)

    async def _close(self, session: AsyncSession) -> None:
        """End `session`'s unit: its ORM session, if made, closed, and its connection back
        to the pool. On the inline SQLite driver a close never waits, so it runs right here,
        without the greenlet `AsyncSession.close` starts (dearer than the rest of a read's
        close); on another driver it may wait, and runs in a task of its own that a
        cancellation cannot interrupt (as `AsyncSession.__aexit__` does, a task a unit of
        work: on a read, dearer than its query)."""
        unit, orm = unit_of(session), orm_of(session)
        if self.closes_at_once:
            unit.end(orm)
        elif unit.connection is not None or (orm is not None and orm._transaction is not None):
            await sqlite_driver_module.finish(asyncio.ensure_future(run_sync(unit.end, orm)))
        else:  # (nothing checked out: nothing that waits)
            unit.end(orm)

    async def dispose(self) -> None:
        await dispose_engine(self.engine)
