"""A unit of work: one connection and its transaction, with an ORM session made only if the
ORM is used, and reads below the ORM (`read_rows`, `read_values`) on the same connection.

`server.core.database.Database.transaction` makes one (`UnitOfWork`) and ends it: committed,
or rolled back, then closed. Its parts are kept for the next unit where making them costs
more than a small read's query (the greenlet a synchronous call runs on, `run_sync`; on the
inline SQLite driver, the connection, `sqlite_driver.Pool`).
"""

from __future__ import annotations

import sys
import threading
from collections.abc import Callable
from functools import partial
from typing import TYPE_CHECKING, Any, TypeVar, cast

import greenlet
from sqlalchemy import Connection, Engine, Executable, Row
from sqlalchemy.exc import MissingGreenlet
from sqlalchemy.ext.asyncio import (
    AsyncEngine,
    AsyncSession,
)
from sqlalchemy.ext.asyncio.result import _ensure_sync_result
from sqlalchemy.orm import Session
from sqlalchemy.orm.util import identity_key
from sqlalchemy.pool import PoolProxiedConnection, QueuePool
from sqlalchemy.util import immutabledict

from server.core import sqlite_driver as sqlite_driver_module
from server.core.changes import (
    CHANGES_KEY,
    ChangeTrackingSession,
    note_begin,
    take,
    wrote,
)
from server.core.rows import execute_rows, pooled_rows_now, rows_now

if TYPE_CHECKING:
    from server.core.database import Database

T = TypeVar("T")

READ_CACHE_KEY = "marsyard.read_cache"  # a unit's info: its database's `ReadCache`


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


AFTER_COMMIT = "marsyard.after_commit"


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


def has_written(session: AsyncSession) -> bool:
    """Whether `session`'s unit of work has written, or has objects to flush (asked of its
    ORM session only if that was made)."""
    if type(session) is not KeptGreenletSession:
        return wrote(session)
    orm = session.orm_session()
    return wrote(session.unit) if orm is None else wrote(orm)


def unit_of(session: AsyncSession) -> Unit:
    return cast(KeptGreenletSession, session).unit


def orm_of(session: AsyncSession) -> UnitSession | None:
    return cast(KeptGreenletSession, session).orm_session()


async def rollback_unit(session: AsyncSession) -> None:
    unit, orm = unit_of(session), orm_of(session)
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

    def __init__(self, db: Database) -> None:  # (server.core.database's)
        self._db = db
        self._session: AsyncSession | None = None

    async def __aenter__(self) -> AsyncSession:
        db = self._db
        info = {CHANGES_KEY: db.changes, READ_CACHE_KEY: db.cache}
        unit = Unit(db.engine.sync_engine, info, inline=db.closes_at_once)
        session = self._session = KeptGreenletSession(db.engine, unit)
        return session

    async def __aexit__(self, _type: Any, error: BaseException | None, _tb: Any) -> None:
        session, self._session = self._session, None
        assert session is not None
        await self._db._end(session, error)  # (an error goes on: None is not a "handled")
