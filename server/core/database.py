"""The database: typed declarative base, the async engine, sessions.

SQLite (WAL) is the embedded default; PostgreSQL works by URL. One owner per session: the
request dependency commits or rolls back; services only flush.
"""

from __future__ import annotations

import asyncio
import datetime as dt
import sys
import threading
from collections.abc import Callable
from functools import partial
from typing import Any, Literal, TypeVar, cast

import greenlet
import orjson
from sqlalchemy import Connection, DateTime, Engine, Executable, MetaData, Row, event, make_url
from sqlalchemy.engine import Dialect
from sqlalchemy.engine.processors import str_to_datetime
from sqlalchemy.exc import MissingGreenlet
from sqlalchemy.ext.asyncio import (
    AsyncEngine,
    AsyncSession,
    create_async_engine,
)
from sqlalchemy.ext.asyncio.result import _ensure_sync_result
from sqlalchemy.orm import DeclarativeBase, Session
from sqlalchemy.orm.util import identity_key
from sqlalchemy.pool import PoolProxiedConnection, QueuePool
from sqlalchemy.types import TypeDecorator
from sqlalchemy.util import immutabledict

from server.core import sqlite_driver as sqlite_driver_module
from server.core.changes import (
    CHANGES_KEY,
    ChangedRow,
    ChangeTrackingSession,
    Collected,
    TableChanges,
    note_begin,
    take,
    wrote,
)
from server.core.errors import AppError
from server.core.rows import execute_rows, pooled_rows_now, rows_now

T = TypeVar("T")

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


class _Worker(greenlet.greenlet):
    """A greenlet that runs one synchronous call after another, each as SQLAlchemy's
    `greenlet_spawn` runs it (an `await_` in it hands its awaitable to the caller)."""

    __sqlalchemy_greenlet_provider__ = True  # (what `await_` asks of the greenlet it is in)


class _Done:
    __slots__ = ("error", "value")

    def __init__(self, value: Any, error: BaseException | None) -> None:
        self.value = value
        self.error = error


def _work(call: Callable[..., Any], args: tuple[Any, ...]) -> None:
    while True:
        try:
            done = _Done(call(*args), None)
        except greenlet.GreenletExit:
            raise
        except BaseException as error:
            done = _Done(None, error)
        call = args = None  # type: ignore[assignment]  # (held by no idle worker)
        parent = greenlet.getcurrent().parent
        assert parent is not None
        call, args = parent.switch(done)


_IDLE_WORKERS = 64  # kept a thread, at most (more are made while that many wait at once)
_idle = threading.local()


async def run_sync(call: Callable[..., T], *args: Any) -> T:
    """`call(*args)` as `AsyncSession.run_sync` runs it (SQLAlchemy's `greenlet_spawn`), on a
    greenlet kept for the next call instead of one made and thrown away a call: making one
    costs more than a small read's query."""
    idle: list[_Worker] | None = getattr(_idle, "workers", None)
    if idle is None:
        idle = _idle.workers = []
    worker = idle.pop() if idle else _Worker(_work)
    here = greenlet.getcurrent()
    worker.parent = here
    worker.gr_context = here.gr_context  # (the task's context variables, as spawn does)
    result: Any = worker.switch(call, args)
    while type(result) is not _Done:  # an awaitable, from `await_`
        try:
            value = await result
        except BaseException:
            result = worker.throw(*sys.exc_info())
        else:
            result = worker.switch(value)
    if not worker.dead and len(idle) < _IDLE_WORKERS:
        worker.gr_context = None
        idle.append(worker)
    error, value = result.error, result.value
    result.error = result.value = None  # (the idle worker's last frame still holds it)
    if error is not None:
        raise error
    return cast(T, value)


# what `AsyncSession.execute` asks of every statement: its rows read before it returns
_PREBUFFERED = immutabledict({"prebuffer_rows": True})


class Unit:
    """What a unit of work holds whether or not it uses the ORM: its one connection, checked
    out by its first statement, and its database transaction, begun there; and its `info`
    (what it collects, `server.core.changes`, and its after-commit callbacks), which its ORM
    session shares once made (`KeptGreenletSession`).

    On the inline SQLite driver a unit whose statements are all read at once (`rows_now`)
    holds the pool's DB-API connection alone (`pooled`), without the SQLAlchemy
    `Connection` and transaction around it (their making, begin, rollback and close cost
    more than a small read's query); anything else (the ORM, a statement SQLAlchemy's way,
    its error) gets a `Connection` on that same DB-API connection, in which the unit goes
    on. Either goes back to the pool as the unit ends, reset as the pool resets it."""

    __slots__ = ("connection", "engine", "info", "inline", "pooled")

    def __init__(self, engine: Engine, info: dict[Any, Any], *, inline: bool) -> None:
        self.engine = engine
        self.info = info
        self.inline = inline  # (the inline SQLite driver: a checkout of an idle one never waits)
        self.connection: Connection | None = None  # (checked out, or None)
        self.pooled: PoolProxiedConnection | None = None  # (checked out, no `Connection` yet)

    def begun(self) -> Connection:
        """The unit's connection, checked out and in its transaction, each if need be.
        Inside `run_sync`: a checkout may wait (a connection made, a ping)."""
        connection = self.connection
        if connection is None:
            pooled, self.pooled = self.pooled, None
            connection = self.connection = (
                self.engine.connect() if pooled is None else Connection(self.engine, pooled)
            )
        self._in_transaction(connection)
        return connection

    def _in_transaction(self, connection: Connection) -> None:
        """`connection`'s transaction begun, and the unit's mark taken, if none is in
        progress (first, or after a commit in the unit)."""
        if connection._transaction is None:
            connection.begin()
            note_begin(self)

    def rows_now(
        self, statement: Executable, params: dict[str, Any], *, plain: bool = False
    ) -> list[Any] | None:
        """`statement`'s rows read at once (`server.core.rows.rows_now`), from anywhere on the
        event loop's thread, on the unit's connection or, on the inline SQLite driver, on one
        idle in the pool (making one waits); None: `execute_rows`, inside `run_sync` (always,
        on another driver)."""
        if not self.inline:
            return None
        connection = self.connection
        if connection is not None:
            self._in_transaction(connection)
            return rows_now(connection, statement, params, plain=plain)
        pooled = self.pooled
        if pooled is None:
            pool = self.engine.pool
            # (one the driver's pool keeps checked out, as its checkout would hand it out,
            # without asking the queue first whether one is idle)
            if type(pool) is sqlite_driver_module.Pool:
                pooled = pool.take_kept()
            if pooled is None:
                if not (isinstance(pool, QueuePool) and pool.checkedin()):
                    return None
                try:
                    pooled = self.engine.raw_connection()
                except MissingGreenlet:  # (the one it took must reconnect first: that waits)
                    return None
            self.pooled = pooled
            note_begin(self)  # (SQLite's own transaction begins with the first statement)
        return pooled_rows_now(self.engine, pooled, statement, params, plain=plain)

    def commit(self, orm: UnitSession | None) -> None:
        """The ORM's commit if it was used (its flush, and on the unit's connection its
        transaction's commit), then the connection's own if the ORM's never held it."""
        if orm is not None and orm.orm_in_use():
            orm.commit()
        connection = self.connection
        if connection is not None and connection._transaction is not None:
            connection.commit()

    def to_roll_back(self, orm: UnitSession | None) -> bool:
        """Whether `rollback` has a transaction to end: the ORM's, or the connection's."""
        connection = self.connection
        return (orm is not None and orm._transaction is not None) or (
            connection is not None and connection._transaction is not None
        )

    def rollback(self, orm: UnitSession | None) -> None:
        if orm is not None and orm._transaction is not None:
            orm.rollback()
        connection = self.connection
        if connection is not None and connection._transaction is not None:
            connection.rollback()

    def end(self, orm: UnitSession | None) -> None:
        """Close the ORM session if used (what it holds expunged, its transaction ended) and
        give the connection back to the pool, its transaction, if any, rolled back."""
        try:
            if orm is not None and orm.orm_in_use():
                orm.close()
        finally:
            connection, self.connection = self.connection, None
            pooled, self.pooled = self.pooled, None
            if connection is not None:
                connection.close()
            elif pooled is not None:
                # (nothing to reset if it never wrote: kept checked out for the next unit,
                # `sqlite_driver.Pool`; else reset as it goes back: rolled back)
                pool = self.engine.pool
                if not (type(pool) is sqlite_driver_module.Pool and pool.keep(pooled)):
                    pooled.close()


class _MadeOnFirstUse:
    """`KeptGreenletSession.sync_session` (and `_proxied`, AsyncSession's name for it): the
    unit's ORM session, made as first asked for, then an attribute of the session's own."""

    def __get__(self, session: KeptGreenletSession | None, _owner: Any) -> Any:
        if session is None:
            return self
        return session._make_orm_session()


class KeptGreenletSession(AsyncSession):
    """The `AsyncSession` of a `Database`'s unit of work (`Unit`).

    Its synchronous `Session` (a `UnitSession`) is made only when first asked for: by the
    ORM (`get`, `execute`, `add`, `flush`...), `run_sync`, or `sync_session` itself. A unit
    whose statements all go below the ORM (`read_rows`) never makes one, nor the
    AsyncSession's own machinery (together dearer than a small read's query); its `info` is
    the unit's, shared by the ORM session once made.

    Its statements (`execute`, and `scalars` and `scalar` through it, `get`, `flush`) each
    run on a greenlet kept for the next (`run_sync`), where `AsyncSession` makes a new one a
    statement (SQLAlchemy's `greenlet_spawn`): making one costs more than the rest of a
    small read's hand-off. So does `run_sync`. What each does is `AsyncSession`'s own, on the
    session's own synchronous `Session`."""

    sync_session = _MadeOnFirstUse()
    _proxied = _MadeOnFirstUse()

    def __init__(self, bind: AsyncEngine, unit: Unit) -> None:
        # (not AsyncSession's own: it makes the synchronous session at once)
        self._async_bind = bind
        self._async_binds = {}
        self.unit = unit

    def _make_orm_session(self) -> UnitSession:
        orm = UnitSession(self.unit)
        self.__dict__["sync_session"] = self.__dict__["_proxied"] = self._assign_proxied(orm)
        return orm

    def orm_session(self) -> UnitSession | None:
        """The unit's ORM session if it was made (None: nothing but statements below it)."""
        return cast("UnitSession | None", self.__dict__.get("sync_session"))

    @property
    def info(self) -> dict[Any, Any]:
        return self.unit.info

    async def execute(
        self,
        statement: Executable,
        params: Any = None,
        *,
        execution_options: Any = immutabledict(),
        bind_arguments: Any = None,
        **kw: Any,
    ) -> Any:
        run = self._statement(
            self.sync_session.execute, statement, params, execution_options, bind_arguments, kw
        )
        return await _ensure_sync_result(await run_sync(run), self.execute)

    async def scalar(
        self,
        statement: Executable,
        params: Any = None,
        *,
        execution_options: Any = immutabledict(),
        bind_arguments: Any = None,
        **kw: Any,
    ) -> Any:
        run = self._statement(
            self.sync_session.scalar, statement, params, execution_options, bind_arguments, kw
        )
        return await run_sync(run)

    @staticmethod
    def _statement(
        method: Callable[..., T],
        statement: Executable,
        params: Any,
        execution_options: Any,
        bind_arguments: Any,
        kw: dict[str, Any],
    ) -> Callable[[], T]:
        """The synchronous session's `method` on `statement`, its rows read before it
        returns (as `AsyncSession` asks of every statement)."""
        if execution_options:
            execution_options = immutabledict(execution_options).union(_PREBUFFERED)
        else:
            execution_options = _PREBUFFERED
        return partial(
            method,
            statement,
            params=params,
            execution_options=execution_options,
            bind_arguments=bind_arguments,
            **kw,
        )

    async def get(self, entity: Any, ident: Any, **kw: Any) -> Any:
        return await run_sync(partial(self.sync_session.get, entity, ident, **kw))

    async def flush(self, objects: Any = None) -> None:
        await run_sync(partial(self.sync_session.flush, objects=objects))

    async def run_sync(self, fn: Callable[..., T], *arg: Any, **kw: Any) -> T:
        return await run_sync(partial(fn, self.sync_session, *arg, **kw))


class UnitSession(ChangeTrackingSession):
    """The ORM session of a `Database`'s unit of work (`Unit`), made when the ORM is first
    used (`KeptGreenletSession`), on the unit's one connection and in its database
    transaction. The ORM's own transaction (a `SessionTransaction`, dearer than a small
    read's query) begins only when the ORM is used (`get`, `execute`, `flush`...), on that
    connection and in that database transaction (SQLAlchemy's Session bound to a Connection,
    `join_transaction_mode="control_fully"`: its commit and its rollback are the
    connection's); a statement below the ORM (`read_rows`, `connection()` while the ORM's
    transaction has not begun) runs on the connection without it. So a request's reads and
    writes, ORM or not, are one transaction on one connection. The unit ends with
    `Unit.end` (`Database._end`)."""

    def __init__(self, unit: Unit) -> None:
        super().__init__(unit.engine, expire_on_commit=False, join_transaction_mode="control_fully")
        self.__dict__["info"] = unit.info  # (the unit's: `Session.info` is made on first use)
        self.unit = unit

    def get_bind(self, mapper: Any = None, **kw: Any) -> Connection:
        """Whatever the ORM runs, on the unit's one connection."""
        return self.unit.begun()

    def connection(self, bind_arguments: Any = None, execution_options: Any = None) -> Connection:
        if self._transaction is None and not bind_arguments and not execution_options:
            return self.unit.begun()  # (no ORM transaction begun for it)
        return super().connection(bind_arguments, execution_options)

    def orm_in_use(self) -> bool:
        """Whether the ORM's transaction began, or it holds objects (to flush, or expunge)."""
        return self._transaction is not None or bool(self.identity_map or self._new)


async def read_rows(
    session: AsyncSession, statement: Executable, params: dict[str, Any] | None = None
) -> list[Row[*tuple[Any, ...]]]:
    """The rows of a read-only Core `statement` (built once, with bind parameters: it is kept
    by identity, `server.core.rows`), run on `session`'s connection below the ORM: in its
    transaction, so it sees what the unit of work wrote, without the ORM's per-statement
    work or objects (several times dearer than a small query itself), and on SQLite below
    SQLAlchemy's own per-execution work too. A statement SQLite reads at once (`rows_now`),
    on a connection checked out already or idle in the pool, is read right here, without
    the greenlet `run_sync` runs it on: nothing in it waits. Neither makes the unit's ORM
    session."""
    params = params or {}
    rows = _read_now(session, statement, params, False)
    return rows if rows is not None else await _read_later(session, statement, params, False)


async def read_values(
    session: AsyncSession, statement: Executable, params: dict[str, Any] | None = None
) -> list[tuple[Any, ...]]:
    """`read_rows`'s rows as plain tuples of the same values, in the statement's column
    order: for a caller that reads them by position (a page's rows unpacked into its
    items), without a `Row` made for each (a third of a row's cost where they are read
    below SQLAlchemy's execution)."""
    params = params or {}
    rows = _read_now(session, statement, params, True)
    return rows if rows is not None else await _read_later(session, statement, params, True)


def _read_now(
    session: AsyncSession, statement: Executable, params: dict[str, Any], plain: bool
) -> list[Any] | None:
    """The rows read right here (`Unit.rows_now`), or None: `_read_later`'s to read."""
    if type(session) is not KeptGreenletSession:
        return None
    orm = session.orm_session()
    transaction = None if orm is None else orm._transaction
    if transaction is None or transaction.is_active:  # (after a failed flush: the ORM's error)
        return session.unit.rows_now(statement, params, plain=plain)
    return None


async def _read_later(
    session: AsyncSession, statement: Executable, params: dict[str, Any], plain: bool
) -> list[Any]:
    """The rows read inside `run_sync` (SQLAlchemy's way, or a checkout that may wait)."""
    if type(session) is KeptGreenletSession and session.orm_session() is None:
        # (no ORM session to make for it)
        return await run_sync(_read_rows_of_unit, session.unit, statement, params, plain)
    return await session.run_sync(_read_rows, statement, params, plain)


def _read_rows(
    session: Session, statement: Executable, params: dict[str, Any], plain: bool
) -> list[Any]:
    return execute_rows(session.connection(), statement, params, plain=plain)


def _read_rows_of_unit(
    unit: Unit, statement: Executable, params: dict[str, Any], plain: bool
) -> list[Any]:
    return execute_rows(unit.begun(), statement, params, plain=plain)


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


AFTER_COMMIT = "marsyard.after_commit"
CommitListener = Callable[[list[ChangedRow]], None]
ChangeListener = Callable[[Collected], None]


def after_commit(session: AsyncSession, callback: Callable[[], None]) -> None:
    """Runs `callback` right after `session`'s unit of work commits (in `Database.transaction`,
    so before a request's response is sent); never if it rolls back."""
    session.info.setdefault(AFTER_COMMIT, []).append(callback)


def held_by(session: AsyncSession, model: type[Any], ident: Any) -> object | None:
    """The object of `model` and primary key `ident` that `session` holds, if any, asked of
    its ORM session only if that was made (a unit of work makes it on the ORM's first use:
    asking `sync_session` would make one to find it empty)."""
    orm: Session | None = (
        session.orm_session() if type(session) is KeptGreenletSession else session.sync_session
    )
    return None if orm is None else orm.identity_map.get(identity_key(model, ident))


def _unit_of(session: AsyncSession) -> Unit:
    return cast(KeptGreenletSession, session).unit


def _orm_of(session: AsyncSession) -> UnitSession | None:
    return cast(KeptGreenletSession, session).orm_session()


async def _rollback(session: AsyncSession) -> None:
    unit, orm = _unit_of(session), _orm_of(session)
    unit.info.pop(AFTER_COMMIT, None)
    take(unit)
    if unit.to_roll_back(orm):
        await run_sync(unit.rollback, orm)


class UnitOfWork:
    """`async with db.transaction() as session:` a unit of work, committed as the block ends,
    rolled back if it raises (an `AppError` that `keeps_changes` is committed, and raised).
    (A class, not an `asynccontextmanager`: a generator and its wrapper a request, on every
    read.)"""

    __slots__ = ("_db", "_session")

    def __init__(self, db: Database) -> None:
        self._db = db
        self._session: AsyncSession | None = None

    async def __aenter__(self) -> AsyncSession:
        db = self._db
        unit = Unit(db.engine.sync_engine, {CHANGES_KEY: db.changes}, inline=db.closes_at_once)
        session = self._session = KeptGreenletSession(db.engine, unit)
        return session

    async def __aexit__(self, _type: Any, error: BaseException | None, _tb: Any) -> None:
        session, self._session = self._session, None
        assert session is not None
        await self._db._end(session, error)  # (an error goes on: None is not a "handled")


class Database:
    """The engine and the units of work of one app; built in the app's lifespan."""

    def __init__(self, url: str, *, sqlite_synchronous: str = "FULL") -> None:
        self.url = url
        self.engine = make_engine(url, sqlite_synchronous=sqlite_synchronous)
        self.changes = TableChanges()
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
        unit, orm = _unit_of(session), _orm_of(session)
        if wrote(unit) if orm is None else wrote(orm):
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
            await _rollback(session)

    async def _close(self, session: AsyncSession) -> None:
        """End `session`'s unit: its ORM session, if made, closed, and its connection back
        to the pool. On the inline SQLite driver a close never waits, so it runs right here,
        without the greenlet `AsyncSession.close` starts (dearer than the rest of a read's
        close); on another driver it may wait, and runs in a task of its own that a
        cancellation cannot interrupt (as `AsyncSession.__aexit__` does, a task a unit of
        work: on a read, dearer than its query)."""
        unit, orm = _unit_of(session), _orm_of(session)
        if self.closes_at_once:
            unit.end(orm)
        elif unit.connection is not None or (orm is not None and orm._transaction is not None):
            await sqlite_driver_module.finish(asyncio.ensure_future(run_sync(unit.end, orm)))
        else:  # (nothing checked out: nothing that waits)
            unit.end(orm)

    async def dispose(self) -> None:
        await dispose_engine(self.engine)
