"""SQLite for the async engine without a thread hand-off on every call.

aiosqlite runs each call (a cursor, an execute, a fetch, a close) on a thread of its own and
wakes the event loop with the result: four hand-offs a statement, each dearer than a small
query itself, and under load the threads fight the event loop for the GIL (measured in
bench/db_paths.py: the hand-offs, not the queries, were most of a read's cost).

This connection speaks the part of aiosqlite's interface that SQLAlchemy's aiosqlite dialect
uses, but runs on the event loop whatever cannot wait: reads (in WAL mode a reader never waits
for a writer) and the statements of a transaction that already holds the write lock. What may
wait goes to the connection's own thread: the statement that takes the write lock (it may wait
`busy_timeout` for another connection or process), batches (`executemany`), and the commit of a
transaction that wrote (its fsync). So a read costs no hand-off and a write two, and the loop
never sleeps on a lock. Calls on one connection never overlap: SQLAlchemy awaits each.

The writers of one engine take their turns in order (`WriteTurns`) before they ask SQLite for
its lock: fifty requests asking SQLite at once starve one another (its busy handler sleeps up
to 100 ms between tries, and some passed the 5 s `busy_timeout`), while waiting in line on the
loop costs nothing. SQLite's own lock still guards against other processes. A turn not had
within `busy_timeout` fails as SQLite would ("database is locked"), so a unit of work that waits
on a second one of its own (which no code should) fails instead of hanging.
"""

from __future__ import annotations

import asyncio
import sqlite3
from collections.abc import Callable, Iterable, Sequence
from concurrent.futures import ThreadPoolExecutor
from typing import Any, TypeVar

T = TypeVar("T")

# statements that only read: run on the loop (anything else that starts a transaction, such
# as an INSERT, a SAVEPOINT or a WITH ... DELETE, takes the lock on the thread)
_READS = ("SELECT", "PRAGMA", "EXPLAIN")


def _reads_only(operation: str) -> bool:
    return operation.lstrip()[:7].upper().startswith(_READS)


class Connection:
    """What SQLAlchemy's aiosqlite adapter calls, over one `sqlite3.Connection`."""

    def __init__(self, connection: sqlite3.Connection, turns: WriteTurns) -> None:
        self._conn = connection
        self._turns = turns
        self._has_turn = False
        self._thread: ThreadPoolExecutor | None = None
        self._tx = _Immediate()  # the adapter's isolation-level setter queues a call here
        self._closed = False

    @property
    def _connection(self) -> sqlite3.Connection | None:
        """aiosqlite's name for the open connection (None once closed)."""
        return None if self._closed else self._conn

    @property
    def in_transaction(self) -> bool:
        return self._conn.in_transaction

    @property
    def isolation_level(self) -> str | None:
        return self._conn.isolation_level

    async def _waiting(self, call: Callable[..., T], *args: Any) -> T:
        """`call(*args)` on this connection's thread. If the caller is cancelled meanwhile,
        the call still finishes before the connection is used again (SQLAlchemy then closes
        it)."""
        if self._thread is None:
            self._thread = ThreadPoolExecutor(1, thread_name_prefix="sqlite")
        future = asyncio.get_running_loop().run_in_executor(self._thread, call, *args)
        try:
            return await asyncio.shield(future)
        except asyncio.CancelledError:
            await asyncio.wait([future])
            raise

    async def _write(self, call: Callable[..., T], *args: Any) -> T:
        """`call(*args)`, a statement that takes SQLite's write lock, in this engine's turn."""
        if not self._has_turn:
            await self._turns.take()
            self._has_turn = True
        try:
            return await self._waiting(call, *args)
        finally:
            if not self._conn.in_transaction:  # failed, or wrote in autocommit: done
                self._end_turn()

    def _end_turn(self) -> None:
        if self._has_turn:
            self._has_turn = False
            self._turns.give_back()

    def cursor(self) -> Cursor:
        return Cursor(self, self._conn.cursor())

    async def execute(self, operation: str, parameters: Sequence[Any] = ()) -> Cursor:
        cursor = self.cursor()
        await cursor.execute(operation, parameters)
        return cursor

    async def commit(self) -> None:
        try:
            if self._conn.in_transaction:
                await self._waiting(self._conn.commit)
        finally:
            self._end_turn()

    async def rollback(self) -> None:
        # no fsync and no lock to wait for: a rollback drops what the transaction wrote
        try:
            self._conn.rollback()
        finally:
            self._end_turn()

    async def create_function(self, *args: Any, **kwargs: Any) -> None:
        self._conn.create_function(*args, **kwargs)

    async def close(self) -> None:
        try:
            if self._conn.in_transaction:
                await self._waiting(self._conn.rollback)
            self._conn.close()
        finally:
            self._closed = True
            self.stop()

    def stop(self) -> None:
        """The adapter's forced close (a connection being thrown away)."""
        self._end_turn()
        if self._thread is not None:
            self._thread.shutdown(wait=False)
            self._thread = None


class Cursor:
    def __init__(self, connection: Connection, cursor: sqlite3.Cursor) -> None:
        self._connection = connection
        self._cursor = cursor

    async def __aenter__(self) -> Cursor:
        return self

    async def __aexit__(self, *_exc: object) -> None:
        await self.close()

    @property
    def description(self) -> Any:
        return self._cursor.description

    @property
    def rowcount(self) -> int:
        return self._cursor.rowcount

    @property
    def lastrowid(self) -> int | None:
        return self._cursor.lastrowid

    @property
    def arraysize(self) -> int:
        return self._cursor.arraysize

    @arraysize.setter
    def arraysize(self, value: int) -> None:
        self._cursor.arraysize = value

    async def execute(self, operation: str, parameters: Sequence[Any] = ()) -> Cursor:
        if self._connection.in_transaction or _reads_only(operation):
            self._cursor.execute(operation, parameters)
        else:
            await self._connection._write(self._cursor.execute, operation, parameters)
        return self

    async def executemany(self, operation: str, rows: Iterable[Sequence[Any]]) -> Cursor:
        if self._connection.in_transaction:
            await self._connection._waiting(self._cursor.executemany, operation, rows)
        else:
            await self._connection._write(self._cursor.executemany, operation, rows)
        return self

    async def fetchall(self) -> list[Any]:
        return self._cursor.fetchall()

    async def fetchone(self) -> Any:
        return self._cursor.fetchone()

    async def fetchmany(self, size: int | None = None) -> list[Any]:
        return self._cursor.fetchmany(self._cursor.arraysize if size is None else size)

    async def close(self) -> None:
        self._cursor.close()


class WriteTurns:
    """The order in which one engine's connections take SQLite's write lock (see the
    module)."""

    def __init__(self, timeout_s: float) -> None:
        self._lock = asyncio.Lock()  # fair: turns are had in the order asked for
        self._timeout_s = timeout_s

    async def take(self) -> None:
        try:
            # (asyncio.timeout, not wait_for: in 3.11 wait_for may time out a granted lock)
            async with asyncio.timeout(self._timeout_s):
                await self._lock.acquire()
        except TimeoutError:
            raise sqlite3.OperationalError("database is locked") from None

    def give_back(self) -> None:
        self._lock.release()


class _Immediate:
    """Stands in for aiosqlite's queue of calls: runs each at once and resolves its future."""

    def put_nowait(self, item: tuple[asyncio.Future[Any], Callable[[], Any]]) -> None:
        future, function = item
        try:
            future.set_result(function())
        except Exception as exc:
            future.set_exception(exc)


def connector(database: str, *, uri: bool = False, busy_timeout_s: float) -> Callable[[], Any]:
    """The engine's `async_creator`: a new connection to `database`, taking its turn to
    write with the engine's other connections."""
    turns = WriteTurns(busy_timeout_s)

    async def connect() -> Connection:
        # the calls of one connection never overlap, but they run on two threads
        return Connection(sqlite3.connect(database, uri=uri, check_same_thread=False), turns)

    return connect
