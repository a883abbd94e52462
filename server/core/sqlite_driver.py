"""SQLite for the async engine: reads on the event loop, writes committed in groups.

aiosqlite runs each call (a cursor, an execute, a fetch, a close) on a thread of its own and
wakes the event loop with the result: four hand-offs a statement, each dearer than a small
query itself, and under load the threads fight the event loop for the GIL (measured in
bench/db_paths.py: the hand-offs, not the queries, were most of a read's cost).

This connection speaks the part of aiosqlite's interface that SQLAlchemy's aiosqlite dialect
uses. Reads run on the event loop, on the connection's own `sqlite3` connection (in WAL mode
a reader never waits for a writer).

Writes go to the engine's one writer (`WriteGroups`): a connection of its own whose
transaction holds the writes of several units of work, each in a savepoint of its own, and
commits them together, with one fsync. A unit of work's first write takes the writer's turn
and opens its savepoint; from then on its statements (reads too, so it reads what it wrote)
run on the writer, on the loop; its commit releases the savepoint (an error in it rolls back
only that savepoint: each unit of work has its own errors) and waits until the group's COMMIT
has returned from the writer's thread. So what a caller is told is committed is on disk as
`synchronous` says (FULL: fsynced), as before; what changed is that fifty requests wait for
one fsync instead of fifty in a row. (One a commit, each request held SQLite's lock across
two wake-ups of a busy event loop and its own fsync: on a loaded machine a request waited
seconds for its turn and some passed the 5 s `busy_timeout`.)

What may wait runs on the writer's thread: the BEGIN that takes SQLite's lock when another
process holds it (tried on the loop first, without waiting), batches (`executemany`), and the
COMMIT (its fsync). Turns are had in the order asked for; a turn that does not change hands
within `busy_timeout` fails as SQLite would ("database is locked"), so a unit of work that
waits on a second one of its own (which no code should) fails instead of hanging, while a
queue that moves, however slowly on a loaded machine, is waited for.
"""

from __future__ import annotations

import asyncio
import collections
import contextlib
import itertools
import logging
import os
import sqlite3
import weakref
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import Future, ThreadPoolExecutor
from typing import Any, TypeVar

import sqlalchemy
from sqlalchemy.dialects.sqlite.aiosqlite import (
    AsyncAdapt_aiosqlite_connection,
    AsyncAdapt_aiosqlite_cursor,
    AsyncAdapt_aiosqlite_dbapi,
)
from sqlalchemy.pool import AsyncAdaptedQueuePool, PoolProxiedConnection
from sqlalchemy.pool.base import _ConnectionFairy
from sqlalchemy.util import EMPTY_DICT, concurrency

T = TypeVar("T")
log = logging.getLogger(__name__)

# What this driver builds on that SQLAlchemy keeps to itself: its adaptation of aiosqlite
# (the cursor's slots and error handling, which `_NowCursor` fills and calls), and its pool's
# invalidation and checked-out connections' slots (`Pool`), as they are from 2.1.10 on
# (2.1.0-2.1.9 lack the cursor's error handling, 2.0 `await_`): hence pyproject.toml's
# `sqlalchemy>=2.1.10,<2.2`. Checked as the module loads, so that a release that renamed
# one fails at start, naming it, not at some later statement or silently.
BUILT_ON: tuple[tuple[Any, str], ...] = (
    (concurrency, "await_"),
    *(
        (AsyncAdapt_aiosqlite_cursor, name)
        for name in (
            "_handle_execute_exception",
            "_adapt_connection",
            "_connection",
            "_cursor",
            "_soft_closed_memoized",
            "_rows",
        )
    ),
    (AsyncAdapt_aiosqlite_connection, "_handle_exception"),
    (AsyncAdaptedQueuePool, "_invalidate"),
    *((_ConnectionFairy, name) for name in ("_pool", "_counter", "_connection_record")),
)


def missing_internals(built_on: Iterable[tuple[Any, str]] = BUILT_ON) -> list[str]:
    """The names in `built_on` that the installed SQLAlchemy lacks ("Class.attribute")."""
    return [f"{owner.__name__}.{name}" for owner, name in built_on if not hasattr(owner, name)]


# what `Pool.keep` reads of the pool itself (set by SQLAlchemy's `Pool.__init__`)
POOL_BUILT_ON = ("_pre_ping", "_recycle")


class UnsupportedSQLAlchemy(ImportError):
    """The installed SQLAlchemy lacks what this driver builds on."""


def check_sqlalchemy(missing: list[str]) -> None:
    """Raise `UnsupportedSQLAlchemy`, naming what is `missing` and what to install, unless
    nothing is."""
    if missing:
        raise UnsupportedSQLAlchemy(
            f"server.core.sqlite_driver builds on SQLAlchemy internals that the installed "
            f"SQLAlchemy {sqlalchemy.__version__} lacks ({', '.join(missing)}): install the "
            f"version pyproject.toml asks for (sqlalchemy>=2.1.10,<2.2)"
        )


check_sqlalchemy(missing_internals())
await_ = concurrency.await_
# group commits between two WAL checkpoints (a group of the link's writer holds up to a
# thousand rows: SQLite's own default, every 1000 pages, comes about as often), and what the
# WAL file is cut back to once it has been copied
CHECKPOINT_EVERY = 50
WAL_SIZE_LIMIT = 4 * 1024 * 1024
# a checkpoint that a write began during, or that could not copy everything, runs again at
# the next commit, up to this many times in a row (`WriteGroups._checkpoint_now_and_then`)
CHECKPOINT_AGAIN = 3
# synchronous levels at which every COMMIT syncs the WAL (NORMAL syncs it at checkpoints only)
_SYNCS_EACH_COMMIT = ("FULL", "EXTRA", "2", "3")

# statements that only read: run on the reading connection (anything else that starts a
# transaction, such as an INSERT, a SAVEPOINT or a WITH ... DELETE, goes to the writer)
_READS = ("SELECT", "PRAGMA", "EXPLAIN")


def reads_only(operation: str) -> bool:
    """Whether `operation` only reads (it runs on the reading connection, or on its unit of
    work's writer once that wrote)."""
    return operation.lstrip()[:7].upper().startswith(_READS)


def _busy(exc: sqlite3.OperationalError) -> bool:
    return "locked" in str(exc) or "busy" in str(exc)


async def finish(future: asyncio.Future[T]) -> T:
    """`future`'s result; if the caller is cancelled meanwhile, the future still finishes
    before the cancellation goes on (what it does to a connection is never left half done)."""
    try:
        return await asyncio.shield(future)
    except asyncio.CancelledError:
        await asyncio.wait([future])
        raise


class _Turn:
    """The writer's turn: a lock whose waiters are all woken when it comes free.

    A unit of work holds the turn without giving the loop a chance to run anything else
    (its statements run on the loop): woken together after a COMMIT, the units waiting take
    it one after another within one pass of the event loop. (An `asyncio.Lock` wakes one
    waiter a release: fifty waiting units took fifty passes of a loop busy with fifty
    requests, and a group's commit waited for all of them.) Woken in the order they asked.
    """

    def __init__(self) -> None:
        self._held = False
        self._waiters: list[asyncio.Future[None]] = []

    def locked(self) -> bool:
        return self._held

    async def acquire(self, timeout_s: float | None = None) -> None:
        """Take the turn; if it does not change hands for `timeout_s` (whoever holds it is
        waiting on something that waits on this), fail as SQLite would. A turn that moves
        on, however slowly on a loaded machine, is waited for."""
        while self._held:
            waiter = asyncio.get_running_loop().create_future()
            self._waiters.append(waiter)
            try:
                # (asyncio.timeout, not wait_for: in 3.11 wait_for may lose a wake-up)
                async with asyncio.timeout(timeout_s):
                    await waiter
            except TimeoutError:
                raise sqlite3.OperationalError("database is locked") from None
            finally:
                if waiter in self._waiters:
                    self._waiters.remove(waiter)
        self._held = True

    def release(self) -> None:
        self._held = False
        waiters, self._waiters = self._waiters, []
        for waiter in waiters:
            if not waiter.done():
                waiter.set_result(None)


class WriteGroups:
    """One engine's writer connection and its group commits (see the module)."""

    def __init__(
        self,
        connect: Callable[[], sqlite3.Connection],
        timeout_s: float,
        *,
        shared: bool,
        checkpoint: Callable[[], bool] | None = None,
    ) -> None:
        self._connect = connect
        self._checkpoint_with = checkpoint
        self._checkpoint_thread: ThreadPoolExecutor | None = None
        self._checkpointing: Future[bool] | None = None
        self._since_checkpoint = 0
        # a write began while the checkpoint ran, and how many times it was run again at once
        self._began_while_checkpointing = False
        self._checkpoint_again = False
        self._checkpointed_again = 0
        self._timeout_s = timeout_s
        self.shared = shared  # in memory: the one connection reads and writes
        self._conn: sqlite3.Connection | None = None
        self._thread: ThreadPoolExecutor | None = None
        self._turn = _Turn()
        self._names = itertools.count(1)
        self._waiting: list[asyncio.Future[None]] = []  # released units of the open group
        self._committer: asyncio.Task[None] | None = None
        self._functions: dict[str, tuple[tuple[Any, ...], dict[str, Any]]] = {}
        self.commits = 0  # group COMMITs made, and the units of work they held
        self.units = 0

    @property
    def connection(self) -> sqlite3.Connection:
        if self._conn is None:
            self._conn = self._connect()
            self._conn.isolation_level = None  # transactions are begun and ended here
            for name, (args, kwargs) in self._functions.items():
                self._conn.create_function(name, *args, **kwargs)
        return self._conn

    def add_function(self, name: str, *args: Any, **kwargs: Any) -> None:
        """A SQL function the reading connections have: the writer has it too (registered
        once, when no statement of it is running: SQLite refuses it then)."""
        if name in self._functions:
            return
        self._functions[name] = (args, kwargs)
        if self._conn is not None:
            self._conn.create_function(name, *args, **kwargs)

    async def _on_thread(self, call: Callable[..., T], *args: Any) -> T:
        if self._thread is None:
            self._thread = ThreadPoolExecutor(1, thread_name_prefix="sqlite-writer")
        return await finish(asyncio.get_running_loop().run_in_executor(self._thread, call, *args))

    async def _take_turn(self) -> None:
        await self._turn.acquire(self._timeout_s)

    async def enter(self) -> str:
        """Take the writer's turn and open a unit of work's savepoint; its name."""
        await self._take_turn()
        try:
            conn = self.connection
            if not conn.in_transaction:
                await self._begin(conn)
            name = f"unit{next(self._names)}"
            conn.execute(f"SAVEPOINT {name}")
        except BaseException:
            self._turn.release()
            raise
        return name

    async def _begin(self, conn: sqlite3.Connection) -> None:
        if self._checkpointing is not None:
            self._began_while_checkpointing = True
        try:  # on the loop, not waiting: another process rarely holds the lock
            conn.execute("PRAGMA busy_timeout=0")
            conn.execute("BEGIN IMMEDIATE")
        except sqlite3.OperationalError as exc:
            if not _busy(exc):
                raise
            await self._on_thread(self._begin_waiting, conn)

    def _begin_waiting(self, conn: sqlite3.Connection) -> None:
        conn.execute(f"PRAGMA busy_timeout={int(self._timeout_s * 1000)}")
        conn.execute("BEGIN IMMEDIATE")

    def release(self, name: str) -> asyncio.Future[None]:
        """The unit of work is done: its savepoint joins the group, and its turn ends. The
        future completes when the group's COMMIT has returned."""
        try:
            self.connection.execute(f"RELEASE {name}")
        except BaseException:
            self.abandon(name)
            raise
        done = asyncio.get_running_loop().create_future()
        self._waiting.append(done)
        self.units += 1
        if self._committer is None:
            self._committer = asyncio.get_running_loop().create_task(
                self._commit(), name="sqlite-group-commit"
            )
        self._turn.release()
        return done

    def abandon(self, name: str) -> None:
        """Roll the unit of work back to its savepoint; its turn ends."""
        try:
            conn = self.connection
            if conn.in_transaction:
                conn.execute(f"ROLLBACK TO {name}")
                conn.execute(f"RELEASE {name}")
        finally:
            self._turn.release()

    def check_group(self, error: BaseException) -> None:
        """After a failed statement: if SQLite rolled the whole transaction back (a full
        disk, an I/O error), the units already released in it are lost, and say so."""
        if self._conn is not None and not self._conn.in_transaction:
            self._fail_waiting(error)

    def _fail_waiting(self, error: BaseException) -> None:
        waiting, self._waiting = self._waiting, []
        for done in waiting:
            if not done.done():
                done.set_exception(
                    sqlite3.OperationalError(f"not committed: the group commit failed: {error}")
                )

    async def _commit(self) -> None:
        """Queued behind the units that asked for a turn before it: they join this group,
        later ones the next."""
        try:
            await self._turn.acquire()
        except BaseException:
            self._committer = None
            raise
        try:
            self._committer = None
            waiting, self._waiting = self._waiting, []
            conn = self.connection
            if not waiting or not conn.in_transaction:
                return
            try:
                await self._on_thread(conn.execute, "COMMIT")
            except BaseException as exc:
                if conn.in_transaction:
                    conn.rollback()
                self._waiting = waiting
                self._fail_waiting(exc)
                if not isinstance(exc, Exception):
                    raise
                return
            self.commits += 1
            self._checkpoint_now_and_then()
            for done in waiting:
                if not done.done():
                    done.set_result(None)
        finally:
            self._turn.release()

    def _checkpoint_now_and_then(self) -> None:
        """Copy the WAL into the database every `CHECKPOINT_EVERY` commits, on a thread and a
        connection of its own. (SQLite's own checkpoint runs inside the COMMIT that passes
        1000 pages, with an fsync of the database file: every unit of work in that group,
        and every one queued behind it, waited for it.) PASSIVE: it never waits for, nor
        holds up, a reader or the writer; what it could not copy is copied next time.

        The WAL starts again from its beginning at the first write that begins once all of
        it has been copied. A write that began while the checkpoint ran, or a checkpoint
        that could not copy everything, left it to grow by another cycle's frames, each
        COMMIT appending past the file's end (see `preallocate_wal`): in bench/abuse.py's
        runs, 2 to 10 cycles of about 50 a run, more on a more loaded machine. So then it
        runs again at the next commit (it has a few frames to copy), up to
        `CHECKPOINT_AGAIN` times."""
        if self._checkpoint_with is None:
            return
        self._since_checkpoint += 1
        if self._checkpointing is not None:
            return
        again = self._checkpoint_again and self._checkpointed_again < CHECKPOINT_AGAIN
        if not again and self._since_checkpoint < CHECKPOINT_EVERY:
            return
        self._checkpointed_again = self._checkpointed_again + 1 if again else 0
        self._since_checkpoint = 0
        self._checkpoint_again = self._began_while_checkpointing = False
        if self._checkpoint_thread is None:
            self._checkpoint_thread = ThreadPoolExecutor(1, thread_name_prefix="sqlite-wal")
        self._checkpointing = self._checkpoint_thread.submit(self._checkpoint_with)
        self._checkpointing.add_done_callback(self._checkpointed)

    def _checkpointed(self, done: Future[bool]) -> None:
        """(On the checkpoint's thread.)"""
        copied_all = not done.cancelled() and done.exception() is None and done.result()
        self._checkpoint_again = self._began_while_checkpointing or not copied_all
        self._checkpointing = None
        if not done.cancelled() and done.exception() is not None:
            log.warning("WAL checkpoint failed: %s", done.exception())

    def close_now(self) -> None:
        """The engine is disposed: close the writer unless a unit of work or a commit is
        using it (it opens again when next needed)."""
        if self._turn.locked() or self._committer is not None:
            return
        if self._conn is not None and not self.shared:
            if self._conn.in_transaction:  # (nothing released waits: no committer)
                self._conn.rollback()
            self._conn.close()
            self._conn = None
        for thread in (self._thread, self._checkpoint_thread):
            if thread is not None:
                thread.shutdown(wait=False)
        self._thread = self._checkpoint_thread = None


class Connection:
    """What SQLAlchemy's aiosqlite adapter calls, over one reading `sqlite3.Connection` and
    the engine's writer."""

    def __init__(self, connection: sqlite3.Connection, groups: WriteGroups) -> None:
        self._conn = connection
        self._groups = groups
        self._unit: str | None = None  # the savepoint of this connection's unit of work
        self._tx = _Immediate()  # the adapter's isolation-level setter queues a call here
        self._closed = False
        self.inline = False  # statements run in the caller's greenlet (`run_inline`)

    @property
    def _connection(self) -> sqlite3.Connection | None:
        """aiosqlite's name for the open connection (None once closed)."""
        return None if self._closed else self._conn

    @property
    def in_transaction(self) -> bool:
        return self._unit is not None

    @property
    def isolation_level(self) -> str | None:
        return self._conn.isolation_level

    def _target(self) -> sqlite3.Connection:
        """The connection a statement runs on: the writer within a unit of work."""
        return self._groups.connection if self._unit is not None else self._conn

    async def _enter_unit(self) -> None:
        if self._unit is None:
            self._unit = await self._groups.enter()

    def needs_no_turn(self, operation: str) -> bool:
        """Whether `operation` runs at once, without waiting for the writer's turn."""
        return self._unit is not None or reads_only(operation)

    def _failed(self, error: BaseException) -> None:
        if self._unit is not None:
            self._groups.check_group(error)

    def read_now(self, operation: str, parameters: Sequence[Any]) -> list[Any]:
        """The rows of `operation`, a read (`reads_only`), run at once where this
        connection's statements run (`server.core.rows`: below SQLAlchemy's execution)."""
        try:
            return self._target().execute(operation, parameters).fetchall()
        except Exception as exc:
            self._failed(exc)
            raise

    def cursor(self) -> Cursor:
        return Cursor(self)

    async def execute(self, operation: str, parameters: Sequence[Any] = ()) -> Cursor:
        cursor = self.cursor()
        await cursor.execute(operation, parameters)
        return cursor

    async def commit(self) -> None:
        if self._unit is None:
            return
        name, self._unit = self._unit, None
        await finish(self._groups.release(name))

    async def rollback(self) -> None:
        self.rollback_now()

    def rollback_now(self) -> None:
        # no fsync and no lock to wait for: a rollback drops what the unit of work wrote
        if self._unit is not None:
            name, self._unit = self._unit, None
            self._groups.abandon(name)

    async def create_function(self, name: str, *args: Any, **kwargs: Any) -> None:
        self._conn.create_function(name, *args, **kwargs)
        if not self._groups.shared:
            self._groups.add_function(name, *args, **kwargs)

    async def close(self) -> None:
        self.close_now()

    def close_now(self) -> None:
        try:
            self.rollback_now()
            if not self._groups.shared:
                self._conn.close()
        finally:
            self._closed = True

    def stop(self) -> None:
        """The adapter's forced close (a connection being thrown away)."""
        if self._unit is not None:
            name, self._unit = self._unit, None
            self._groups.abandon(name)


class Cursor:
    def __init__(self, connection: Connection) -> None:
        self._connection = connection
        self._cursor: sqlite3.Cursor | None = None
        self._arraysize = 1

    async def __aenter__(self) -> Cursor:
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self.close()

    def _on(self, target: sqlite3.Connection) -> sqlite3.Cursor:
        if self._cursor is None or self._cursor.connection is not target:
            if self._cursor is not None:
                self._cursor.close()
            self._cursor = target.cursor()
            self._cursor.arraysize = self._arraysize
        return self._cursor

    @property
    def description(self) -> Any:
        return None if self._cursor is None else self._cursor.description

    @property
    def rowcount(self) -> int:
        return -1 if self._cursor is None else self._cursor.rowcount

    @property
    def lastrowid(self) -> int | None:
        return None if self._cursor is None else self._cursor.lastrowid

    @property
    def arraysize(self) -> int:
        return self._arraysize

    @arraysize.setter
    def arraysize(self, value: int) -> None:
        self._arraysize = value
        if self._cursor is not None:
            self._cursor.arraysize = value

    async def execute(self, operation: str, parameters: Sequence[Any] = ()) -> Cursor:
        connection = self._connection
        if not reads_only(operation):
            await connection._enter_unit()
        self.execute_now(operation, parameters)
        return self

    def execute_now(self, operation: str, parameters: Sequence[Any]) -> None:
        """`execute`, for a statement that needs no turn of the writer: a read, or any
        statement of a unit of work that holds it already (`Connection.needs_no_turn`)."""
        connection = self._connection
        cursor = self._on(connection._target())
        try:
            cursor.execute(operation, parameters)
        except Exception as exc:
            connection._failed(exc)
            raise

    async def executemany(self, operation: str, rows: Iterable[Sequence[Any]]) -> Cursor:
        connection = self._connection
        await connection._enter_unit()
        cursor = self._on(connection._target())
        try:  # a batch may be long: off the loop (the unit holds the writer meanwhile)
            await connection._groups._on_thread(cursor.executemany, operation, rows)
        except Exception as exc:
            connection._failed(exc)
            raise
        return self

    async def fetchall(self) -> list[Any]:
        return self.fetchall_now()

    def fetchall_now(self) -> list[Any]:
        return [] if self._cursor is None else self._cursor.fetchall()

    async def fetchone(self) -> Any:
        return None if self._cursor is None else self._cursor.fetchone()

    async def fetchmany(self, size: int | None = None) -> list[Any]:
        if self._cursor is None:
            return []
        return self._cursor.fetchmany(self._arraysize if size is None else size)

    async def close(self) -> None:
        self.close_now()

    def close_now(self) -> None:
        if self._cursor is not None:
            self._cursor.close()


class _Immediate:
    """Stands in for aiosqlite's queue of calls: runs each at once and resolves its future."""

    def put_nowait(self, item: tuple[asyncio.Future[Any], Callable[[], Any]]) -> None:
        future, function = item
        try:
            future.set_result(function())
        except Exception as exc:
            future.set_exception(exc)


class _NowCursor(AsyncAdapt_aiosqlite_cursor):
    """SQLAlchemy's cursor over a `Connection`. Making and closing one never waits, so they
    run right here, in the caller's greenlet on the event loop's thread, instead of each
    being handed to the loop through a greenlet switch (SQLAlchemy's `await_`, dearer than a
    small read). A statement keeps its one hand-off: SQLAlchemy's `AsyncConnection.execute`
    requires one (it refuses a driver that never awaits)."""

    __slots__ = ()

    def __init__(self, adapt_connection: _NowConnection) -> None:
        connection: Any = adapt_connection._connection  # (a `Connection`)
        self._adapt_connection = adapt_connection
        self._connection = connection
        self._cursor = connection.cursor()  # (its __aenter__ returns it)
        self._soft_closed_memoized = EMPTY_DICT
        self._rows = collections.deque()

    def close(self) -> None:
        self._rows.clear()
        cursor: Any = self._cursor  # (a `Cursor`)
        cursor.close_now()

    def execute(self, operation: Any, parameters: Any = None) -> Any:
        """A statement run inside `run_inline` that needs no turn of the writer runs right
        here, its rows fetched, with no hand-off to the loop (the adapter's two greenlet
        switches, its lock and three coroutines, most of a small read's driver cost).
        Anything else (a unit of work's first write) goes through the adapter, which waits."""
        connection: Any = self._connection  # (a `Connection`)
        if not (connection.inline and connection.needs_no_turn(operation)):
            return super().execute(operation, parameters)
        cursor: Any = self._cursor  # (a `Cursor`)
        try:
            cursor.execute_now(operation, () if parameters is None else parameters)
            if cursor.description:
                self._rows = collections.deque(cursor.fetchall_now())
        except BaseException as error:
            self._handle_execute_exception(error)
            if not isinstance(error, Exception):
                raise
            self._adapt_connection._handle_exception(error)
        return None


class _NowConnection(AsyncAdapt_aiosqlite_connection):
    """SQLAlchemy's connection over a `Connection` (see `_NowCursor`): its rollback and its
    close never wait, and a commit of a connection that wrote nothing has nothing to wait
    for."""

    __slots__ = ()
    _cursor_cls = _NowCursor  # type: ignore[assignment]
    _connection: Connection  # type: ignore[assignment]

    def rollback(self) -> None:
        if self._connection._connection is not None:
            self._connection.rollback_now()

    def commit(self) -> None:
        if self._connection.in_transaction:
            super().commit()

    def close(self) -> None:
        # never waits either: so a session's close, which may close a connection the pool
        # has no room for, needs no greenlet (`Database._close`)
        self._connection.close_now()


class _NowDBAPI(AsyncAdapt_aiosqlite_dbapi):
    """The DB-API module SQLAlchemy's aiosqlite dialect is given (`module=`): connections
    made by the engine's `async_creator`, wrapped in `_NowConnection`."""

    def connect(self, *_args: Any, **kwargs: Any) -> _NowConnection:
        return _NowConnection(self, await_(kwargs["async_creator_fn"]()))


def dbapi() -> Any:
    """The `module` for `create_async_engine` of an engine made with `connector`."""
    import aiosqlite

    return _NowDBAPI(aiosqlite, sqlite3)


# idle connections a pool keeps checked out for the next checkout (`Pool`): a read-only unit
# of work awaits nothing between its first statement and its end, so few overlap
KEPT_CHECKED_OUT = 4


class Pool(AsyncAdaptedQueuePool):
    """The pool of an engine on this driver (a file database): SQLAlchemy's queue pool, with
    a few of its idle connections kept checked out, for the next checkout.

    A checkout and its return cost more than a small read's query (a `_ConnectionFairy`
    made with its finalizer, the queue's get and put, the reset on return); a read-only unit
    of work pays both for a connection it gives back as it took it. One given back with no
    unit of work of this driver's in it (`Connection.in_transaction` false: it never wrote)
    has nothing to reset (the driver's rollback ends that unit and nothing else:
    `_NowConnection.rollback`), so `keep` keeps it checked out as it is, and `connect` hands
    it out before anything in the queue (a `Connection` made on it goes back to the queue as
    any other does).

    The pool's own rules hold: a kept connection counts against its size and overflow (it
    is checked out), and is idle as the pool reports it (`checkedin`, `checkedout`,
    `status`); `dispose`, and an invalidation of the pool's connections (a disconnect), give
    every kept one back to the queue first, where SQLAlchemy closes or replaces it as it
    would. A pool with checkout, checkin or reset listeners, pre-ping or recycling keeps
    none: each checkout there is SQLAlchemy's. (An engine is disposed before it is dropped,
    `dispose_engine`: the kept connections of one dropped without are closed by SQLAlchemy's
    clean-up of a connection never given back, which warns.)"""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        check_sqlalchemy([f"Pool.{name}" for name in POOL_BUILT_ON if not hasattr(self, name)])
        self._kept: list[PoolProxiedConnection] = []

    def connect(self) -> PoolProxiedConnection:
        kept = self.take_kept()
        return super().connect() if kept is None else kept

    def take_kept(self) -> PoolProxiedConnection | None:
        """A kept connection, checked out, as `connect` hands it out first; None: none is
        kept (then `connect` goes to the queue)."""
        kept = self._kept
        if kept:
            if not self.dispatch.checkout:
                return kept.pop()
            self._give_back_kept()  # (a listener since: each checkout is SQLAlchemy's)
        return None

    def keep(self, pooled: PoolProxiedConnection) -> bool:
        """Keep `pooled`, checked out of this pool and held by no `Connection`, for the next
        checkout, if nothing in it needs a reset. False: the caller closes it (it goes back
        to the queue, reset)."""
        fairy: Any = pooled  # (a `_ConnectionFairy`)
        if (
            len(self._kept) >= KEPT_CHECKED_OUT
            or fairy._pool is not self  # (a pool that `dispose` replaced, or another's)
            or fairy._counter != 1
            or fairy._connection_record is None  # (detached)
            or self._pre_ping
            or self._recycle > -1
            or self.dispatch.checkout
            or self.dispatch.checkin
            or self.dispatch.reset
        ):
            return False
        connection = pooled.dbapi_connection  # (None once invalidated)
        if type(connection) is not _NowConnection:
            return False
        inner = connection._connection
        if inner._closed or inner.in_transaction:
            return False
        self._kept.append(pooled)
        return True

    def _give_back_kept(self) -> None:
        kept, self._kept = self._kept, []
        for pooled in kept:
            pooled.close()

    def dispose(self) -> None:
        self._give_back_kept()
        super().dispose()

    def _invalidate(
        self,
        connection: PoolProxiedConnection,
        exception: BaseException | None = None,
        _checkin: bool = True,
    ) -> None:
        super()._invalidate(connection, exception, _checkin)
        self._give_back_kept()  # (each replaced at its next checkout from the queue)

    def checkedin(self) -> int:
        return super().checkedin() + len(self._kept)

    def checkedout(self) -> int:
        return super().checkedout() - len(self._kept)


_WRITERS: weakref.WeakKeyDictionary[Any, WriteGroups] = weakref.WeakKeyDictionary()


def writer_of(engine: Any) -> WriteGroups | None:
    """The writer of an engine made with this driver (its counts: `commits`, `units`)."""
    return _WRITERS.get(getattr(engine, "sync_engine", engine))


def run_inline(connection: Any, call: Callable[[], T]) -> T:
    """`call()`, whose statements run on SQLAlchemy's (sync) `connection`, each without a
    hand-off to the event loop where it needs none (`_NowCursor.execute`), if `connection`
    is one of this driver's; otherwise just `call()`.

    Only for a caller that runs inside `AsyncSession.run_sync` (or the like): SQLAlchemy's
    `AsyncConnection.execute` refuses a statement that never hands off, as it would from a
    driver that is not async, so the connection runs inline only for the call's duration."""
    dbapi_connection = connection.connection.dbapi_connection
    if not isinstance(dbapi_connection, _NowConnection):
        return call()
    inner = dbapi_connection._connection
    inner.inline = True
    try:
        return call()
    finally:
        inner.inline = False


def inline_connection_of(connection: Any) -> Connection | None:
    """This driver's connection under SQLAlchemy's (sync) `connection`, or None (another
    driver, or no DB-API connection: closed or invalidated)."""
    proxied = connection._dbapi_connection
    if proxied is None:
        return None
    return inline_connection_of_pooled(proxied)


def inline_connection_of_pooled(pooled: Any) -> Connection | None:
    """This driver's connection under the pool's DB-API connection `pooled` (a
    `PoolProxiedConnection`), or None (another driver, or invalidated)."""
    dbapi_connection = pooled.dbapi_connection
    if type(dbapi_connection) is not _NowConnection:
        return None
    return dbapi_connection._connection


def preallocate_wal(conn: sqlite3.Connection, size: int) -> None:
    """Extend the WAL file of `conn`'s database to `size` bytes of written zeros, once: so a
    COMMIT that takes the WAL past its longest yet overwrites blocks the file has, and its
    sync (fdatasync) flushes data alone.

    A COMMIT that appends past the file's end also changes the file's size and allocates
    blocks, so its sync waits for a commit of the file system's journal, which every process
    writing on that disk shares. Probed in bench/abuse.py on a shared machine (twelve runs),
    42 of the 48 COMMITs whose sync blocked for over 60 ms (up to 222) had appended; those
    appending waited in their sync 50 ms at their p99, those overwriting in the same seconds
    6 ms. And the WAL goes past its longest yet whenever a checkpoint has not copied all of
    it when the next write begins (see `WriteGroups._checkpoint_now_and_then`).

    Zeros past the WAL's frames are what SQLite finds after any restart of its WAL (there,
    frames of an older generation): recovery stops at the first frame that is not of the
    current one. Done holding the write lock, so no other process appends frames meanwhile;
    skipped if another holds it. (On the loop, when the writer opens: at the first write of
    a server's life, a few ms.)"""
    (path,) = [row[2] for row in conn.execute("PRAGMA database_list") if row[1] == "main"]
    if not path:
        return
    conn.execute("PRAGMA busy_timeout=0")
    try:
        conn.execute("BEGIN IMMEDIATE")  # (opens the WAL file, creating it if need be)
    except sqlite3.OperationalError as exc:
        if not _busy(exc):
            raise
        return
    try:
        with open(f"{path}-wal", "r+b") as wal:
            end = wal.seek(0, 2)
            if end < size:
                chunk = b"\0" * min(size - end, 1024 * 1024)
                while end < size:
                    end += wal.write(chunk[: size - end])
                wal.flush()
                getattr(os, "fdatasync", os.fsync)(wal.fileno())  # (macOS has no fdatasync)
    except OSError as exc:  # (a full disk): SQLite extends the file itself, as before
        log.warning("the WAL could not be written out in advance: %s", exc)
    finally:
        conn.execute("ROLLBACK")


def register_writer(engine: Any, groups: WriteGroups) -> None:
    _WRITERS[getattr(engine, "sync_engine", engine)] = groups


def connector(
    database: str,
    *,
    uri: bool = False,
    busy_timeout_s: float,
    synchronous: str = "FULL",
) -> tuple[Callable[[], Any], WriteGroups]:
    """The engine's `async_creator` (a new reading connection to `database`) and the writer
    the engine's connections share."""
    in_memory = database == ":memory:" or "mode=memory" in database

    def open_connection() -> sqlite3.Connection:
        # a connection's calls never overlap, but they run on two threads (loop, writer)
        return sqlite3.connect(database, uri=uri, check_same_thread=False)

    def open_writer() -> sqlite3.Connection:
        conn = open_connection()
        conn.execute("PRAGMA journal_mode=WAL")
        conn.execute(f"PRAGMA synchronous={synchronous}")
        conn.execute("PRAGMA foreign_keys=ON")
        conn.execute("PRAGMA wal_autocheckpoint=0")  # checkpoints run off its path (below)
        conn.execute(f"PRAGMA journal_size_limit={WAL_SIZE_LIMIT}")
        if synchronous.upper() in _SYNCS_EACH_COMMIT:
            preallocate_wal(conn, WAL_SIZE_LIMIT)
        return conn

    def checkpoint() -> bool:
        """Whether it copied all the WAL held."""
        with contextlib.closing(open_connection()) as conn:
            conn.execute(f"PRAGMA busy_timeout={int(busy_timeout_s * 1000)}")
            conn.execute(f"PRAGMA synchronous={synchronous}")
            _blocked, frames, copied = conn.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()
            return bool(frames == copied)

    shared: list[sqlite3.Connection] = []
    groups = WriteGroups(
        lambda: shared[0] if in_memory else open_writer(),
        busy_timeout_s,
        shared=in_memory,
        checkpoint=None if in_memory else checkpoint,
    )

    async def connect() -> Connection:
        if in_memory:  # one database a connection: the one connection reads and writes
            if not shared:
                shared.append(open_connection())
            return Connection(shared[0], groups)
        return Connection(open_connection(), groups)

    return connect, groups
