"""SQLite without a hand-off on every call (`server.core.sqlite_driver`): reads run on the
event loop, what may wait for a lock on the connection's thread, so a write held up by another
process never stalls the reads of everyone else; and it behaves as a database should."""

from __future__ import annotations

import asyncio
import contextlib
import os
import sqlite3
import threading
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest
import sqlalchemy
from sqlalchemy import event, text
from sqlalchemy.exc import IntegrityError, OperationalError
from sqlalchemy.ext.asyncio import AsyncEngine, async_sessionmaker
from sqlalchemy.orm import Session

from server.core import sqlite_driver
from server.core.database import dispose_engine, make_engine
from server.core.sqlite_driver import run_inline, writer_of
from server.core.unit_of_work import read_rows


@pytest.fixture
async def engine(tmp_path: Path) -> AsyncIterator[AsyncEngine]:
    engine = make_engine(f"sqlite+aiosqlite:///{tmp_path / 'driver.db'}")

    @event.listens_for(engine.sync_engine, "connect")
    def _thread_of(dbapi_connection: Any, _record: Any) -> None:
        # the thread a statement runs on, as SQL sees it
        dbapi_connection.create_function("thread_of", 0, threading.get_ident)

    async with engine.begin() as conn:
        await conn.execute(text("CREATE TABLE notes (id INTEGER PRIMARY KEY, body TEXT UNIQUE)"))
    yield engine
    await dispose_engine(engine)


async def test_what_is_written_is_read_back_and_what_is_rolled_back_is_not(
    engine: AsyncEngine,
) -> None:
    async with engine.begin() as conn:
        await conn.execute(text("INSERT INTO notes (body) VALUES (:b)"), [{"b": "a"}, {"b": "b"}])
        await conn.execute(text("INSERT INTO notes (body) VALUES ('c')"))
    with pytest.raises(RuntimeError):
        async with engine.begin() as conn:
            await conn.execute(text("INSERT INTO notes (body) VALUES ('never')"))
            raise RuntimeError("the unit of work failed")
    with pytest.raises(IntegrityError):
        async with engine.begin() as conn:
            await conn.execute(text("INSERT INTO notes (body) VALUES ('a')"))
    async with engine.connect() as conn:
        bodies = (await conn.execute(text("SELECT body FROM notes ORDER BY id"))).scalars().all()
    assert bodies == ["a", "b", "c"]


async def test_reads_run_on_the_loop_and_a_commit_on_the_writers_thread(
    engine: AsyncEngine,
) -> None:
    """A read costs no hand-off; the COMMIT (its fsync) never runs on the loop."""
    loop_thread = threading.get_ident()
    committed_on: list[int] = []
    writer = writer_of(engine)
    assert writer is not None
    original = writer._on_thread

    async def spy(call: Any, *args: Any) -> Any:
        def on_thread() -> Any:
            committed_on.append(threading.get_ident())
            return call(*args)

        return await original(on_thread)

    writer._on_thread = spy  # type: ignore[method-assign]
    async with engine.begin() as conn:
        read_on = (await conn.execute(text("SELECT thread_of()"))).scalar_one()
        await conn.execute(text("INSERT INTO notes (body) VALUES ('y')"))
    assert read_on == loop_thread, "a read was handed to a thread"
    assert committed_on and loop_thread not in committed_on, "a commit ran on the event loop"


async def test_a_units_statements_run_inline_see_its_own_writes_and_fail_as_sql_does(
    engine: AsyncEngine,
) -> None:
    """`read_rows` runs its statement without a hand-off (`run_inline`): a unit of work's
    first write there still takes the writer's turn, its reads then see what it wrote, a bad
    statement fails with SQLAlchemy's error and the unit goes on; afterwards the connection
    serves an `AsyncConnection` (which requires a hand-off a statement) as before."""
    sessions = async_sessionmaker(engine)

    def insert(session: Session, body: str) -> None:
        connection = session.connection()
        statement = text("INSERT INTO notes (body) VALUES (:b)")
        run_inline(connection, lambda: connection.execute(statement, {"b": body}))

    async with sessions() as session, session.begin():
        assert await read_rows(session, text("SELECT body FROM notes")) == []
        await session.run_sync(insert, "inline")
        with pytest.raises(OperationalError):
            await read_rows(session, text("SELECT no_such_column FROM notes"))
        rows = await read_rows(session, text("SELECT body, thread_of() FROM notes"))
    assert [tuple(row) for row in rows] == [("inline", threading.get_ident())]
    async with engine.connect() as conn:
        bodies = (await conn.execute(text("SELECT body FROM notes"))).scalars().all()
    assert bodies == ["inline"], "the unit of work was not committed"


async def test_units_of_work_at_once_share_a_commit_and_each_has_its_own_error(
    engine: AsyncEngine,
) -> None:
    """Twenty requests writing at once: one of them breaks a unique constraint. It alone
    fails, with its own IntegrityError; the others commit, in fewer commits than units."""
    writer = writer_of(engine)
    assert writer is not None
    async with engine.begin() as conn:
        await conn.execute(text("INSERT INTO notes (body) VALUES ('taken')"))
    commits_before = writer.commits

    async def write(n: int) -> None:
        async with engine.begin() as conn:
            await conn.execute(text("INSERT INTO notes (body) VALUES (:b)"), {"b": f"n{n}"})
            body = "taken" if n == 7 else f"m{n}"
            await conn.execute(text("INSERT INTO notes (body) VALUES (:b)"), {"b": body})

    results = await asyncio.gather(*(write(n) for n in range(20)), return_exceptions=True)
    failed = [n for n, result in enumerate(results) if isinstance(result, BaseException)]
    assert failed == [7]
    assert isinstance(results[7], IntegrityError)
    async with engine.connect() as conn:
        bodies = set((await conn.execute(text("SELECT body FROM notes"))).scalars().all())
    expected = {"taken"} | {f"n{n}" for n in range(20) if n != 7}
    expected |= {f"m{n}" for n in range(20) if n != 7}
    assert bodies == expected  # n7's first insert went with its savepoint
    assert writer.commits - commits_before < 19, "every unit of work had a commit of its own"


async def test_a_failed_group_commit_fails_every_unit_in_it_and_the_next_group_works(
    engine: AsyncEngine,
) -> None:
    """No unit of work hears "committed" from a COMMIT that failed. (A deferred foreign
    key is checked only at COMMIT: one that is broken makes the group's COMMIT fail.)"""
    async with engine.begin() as conn:
        await conn.execute(
            text(
                "CREATE TABLE refs (id INTEGER PRIMARY KEY, note_id INTEGER REFERENCES notes(id)"
                " DEFERRABLE INITIALLY DEFERRED)"
            )
        )

    async def write(body: str, note_id: int | None = None) -> None:
        async with engine.begin() as conn:
            await conn.execute(text("INSERT INTO notes (body) VALUES (:b)"), {"b": body})
            if note_id is not None:
                await conn.execute(text("INSERT INTO refs (note_id) VALUES (:n)"), {"n": note_id})

    results = await asyncio.gather(
        write("a"), write("broken", note_id=999), write("c"), return_exceptions=True
    )
    assert all(isinstance(result, Exception) for result in results), results
    async with engine.connect() as conn:
        assert (await conn.execute(text("SELECT count(*) FROM notes"))).scalar_one() == 0
    await write("after")
    async with engine.connect() as conn:
        bodies = (await conn.execute(text("SELECT body FROM notes"))).scalars().all()
    assert bodies == ["after"]


async def test_a_write_held_up_by_another_process_does_not_stall_reads(
    engine: AsyncEngine, tmp_path: Path
) -> None:
    other_process = sqlite3.connect(tmp_path / "driver.db", isolation_level=None)
    other_process.execute("BEGIN IMMEDIATE")  # holds the write lock
    try:

        async def write() -> None:
            async with engine.begin() as conn:
                await conn.execute(text("INSERT INTO notes (body) VALUES ('waited')"))

        writing = asyncio.create_task(write())
        await asyncio.sleep(0.2)  # let it reach the lock and wait there
        async with engine.connect() as conn:
            count = (await conn.execute(text("SELECT count(*) FROM notes"))).scalar_one()
        assert count == 0
        # the lock is still held, so the write cannot have finished: the read went past it
        assert not writing.done()
    finally:
        other_process.execute("COMMIT")
        other_process.close()
    await asyncio.wait_for(writing, timeout=30)
    async with engine.connect() as conn:
        bodies = (await conn.execute(text("SELECT body FROM notes"))).scalars().all()
    assert bodies == ["waited"]


async def test_many_writers_at_once_each_get_their_turn(engine: AsyncEngine) -> None:
    """Fifty units of work writing at once (a class starting its runs) all commit: none is
    starved past the busy timeout by the others."""

    async def write(n: int) -> None:
        async with engine.begin() as conn:
            await conn.execute(text("INSERT INTO notes (body) VALUES (:b)"), {"b": f"n{n}"})
            await asyncio.sleep(0)  # others run meanwhile, and queue for the lock
            await conn.execute(
                text("UPDATE notes SET body = body || '!' WHERE body = :b"), {"b": f"n{n}"}
            )

    await asyncio.gather(*(write(n) for n in range(50)))
    async with engine.connect() as conn:
        count = (
            await conn.execute(text("SELECT count(*) FROM notes WHERE body LIKE '%!'"))
        ).scalar_one()
    assert count == 50


async def test_a_unit_of_work_waiting_on_its_own_second_one_fails_instead_of_hanging(
    tmp_path: Path,
) -> None:
    """Which no code should do: the second unit of work cannot have the writer's turn while
    the first holds it, and says so ("database is locked") once the turn has not moved for
    the busy timeout, instead of waiting for ever."""
    from server.core import sqlite_driver

    connect, writer = sqlite_driver.connector(
        str(tmp_path / "turns.db"), busy_timeout_s=0.5, synchronous="FULL"
    )
    first, second = await connect(), await connect()
    try:
        await first.execute("CREATE TABLE t (x INTEGER)")
        await first.commit()
        await first.execute("INSERT INTO t VALUES (1)")  # holds the turn
        with pytest.raises(sqlite3.OperationalError, match="locked"):
            await asyncio.wait_for(second.execute("INSERT INTO t VALUES (2)"), timeout=30)
        await first.commit()
        await second.execute("INSERT INTO t VALUES (3)")  # the turn moved on: had at once
        await second.commit()
        rows = (await first.execute("SELECT x FROM t ORDER BY x")).fetchall
        assert await rows() == [(1,), (3,)]
    finally:
        await first.close()
        await second.close()
        writer.close_now()


async def _write_rows(connect: Any, rows: range) -> None:
    conn = await connect()
    try:
        for x in rows:
            await conn.execute("INSERT INTO t VALUES (?)", (x,))
            await conn.commit()
    finally:
        await conn.close()


def _wal_file_of(path: Path) -> os.stat_result:
    return Path(f"{path}-wal").stat()


async def test_the_wal_is_written_out_in_advance_when_every_commit_syncs_it(
    tmp_path: Path,
) -> None:
    """A COMMIT that appends past the WAL file's end changes its size and allocates blocks,
    so its fsync waits for the file system's journal, shared with every process on the disk;
    with the WAL's blocks written in advance, a COMMIT overwrites them (at NORMAL, where a
    COMMIT syncs nothing, nothing is written in advance)."""
    from server.core import sqlite_driver

    for synchronous, in_advance in (("FULL", True), ("NORMAL", False)):
        path = tmp_path / f"{synchronous}.db"
        connect, writer = sqlite_driver.connector(
            str(path), busy_timeout_s=1.0, synchronous=synchronous
        )
        conn = await connect()
        try:
            await conn.execute("CREATE TABLE t (x INTEGER)")
            await conn.commit()
            wal = _wal_file_of(path)
            written = wal.st_size >= sqlite_driver.WAL_SIZE_LIMIT
            assert written == in_advance, (synchronous, wal.st_size)
            if in_advance:  # blocks on the disk, not a hole
                assert wal.st_blocks * 512 >= sqlite_driver.WAL_SIZE_LIMIT
        finally:
            await conn.close()
            writer.close_now()


async def test_what_was_committed_over_a_wal_written_in_advance_survives_a_crash(
    tmp_path: Path,
) -> None:
    """The zeros past the WAL's frames are not frames: a copy of the files taken while the
    server runs (as a crash leaves them) has every committed row, before the WAL started
    again from its beginning and after."""
    import shutil

    from server.core import sqlite_driver

    path = tmp_path / "crash.db"
    connect, writer = sqlite_driver.connector(str(path), busy_timeout_s=1.0, synchronous="FULL")

    def rows_of_a_copy(name: str) -> list[int]:
        copy = tmp_path / name
        shutil.copy(path, copy)
        shutil.copy(f"{path}-wal", f"{copy}-wal")  # (no -shm: rebuilt from the WAL)
        with contextlib.closing(sqlite3.connect(copy)) as db:
            return [x for (x,) in db.execute("SELECT x FROM t ORDER BY x")]

    try:
        first = await connect()
        await first.execute("CREATE TABLE t (x INTEGER)")
        await first.commit()
        await first.close()
        await _write_rows(connect, range(20))
        assert rows_of_a_copy("first.db") == list(range(20))
        with contextlib.closing(sqlite3.connect(path)) as other:  # all copied: next, a restart
            assert other.execute("PRAGMA wal_checkpoint(PASSIVE)").fetchone()[0] == 0
        await _write_rows(connect, range(20, 25))
        assert rows_of_a_copy("restarted.db") == list(range(25))
    finally:
        writer.close_now()


async def test_a_checkpoint_a_write_began_during_runs_again_at_the_next_commit(
    tmp_path: Path,
) -> None:
    """The WAL starts again from its beginning at the first write that begins once all of it
    was copied; a write that began while the checkpoint ran left it to grow by another
    cycle's frames. Such a checkpoint (or one that could not copy everything) runs again at
    the next commit, up to `CHECKPOINT_AGAIN` times, instead of `CHECKPOINT_EVERY` later."""
    from server.core import sqlite_driver

    connect, writer = sqlite_driver.connector(
        str(tmp_path / "again.db"), busy_timeout_s=1.0, synchronous="NORMAL"
    )
    running, finish = threading.Event(), threading.Event()
    runs: list[float] = []
    copied_all = [True]

    def checkpoint() -> bool:  # held until the test lets it finish
        runs.append(0)
        running.set()
        assert finish.wait(10)
        return copied_all[0]

    writer._checkpoint_with = checkpoint
    conn = await connect()

    async def commit() -> None:
        await conn.execute("INSERT INTO t VALUES (1)")
        await conn.commit()

    async def checkpoint_done() -> None:
        running_now = writer._checkpointing
        if running_now is not None:  # (its own callback runs first: it is done with it)
            await asyncio.wrap_future(running_now)

    try:
        await conn.execute("CREATE TABLE t (x INTEGER)")
        await conn.commit()
        for _ in range(sqlite_driver.CHECKPOINT_EVERY - 1):
            await commit()
        assert await asyncio.to_thread(running.wait, 10) and len(runs) == 1
        await commit()  # began while the checkpoint ran
        finish.set()
        await checkpoint_done()
        await commit()
        await checkpoint_done()
        assert len(runs) == 2  # again at once
        await commit()
        await checkpoint_done()
        assert len(runs) == 2  # undisturbed, all copied: not again

        copied_all[0] = False  # could not copy everything, every time
        for _ in range(sqlite_driver.CHECKPOINT_EVERY + sqlite_driver.CHECKPOINT_AGAIN + 2):
            await commit()
            await checkpoint_done()
        assert len(runs) == 3 + sqlite_driver.CHECKPOINT_AGAIN  # then it waits its turn
    finally:
        finish.set()
        await conn.close()
        writer.close_now()


def test_the_installed_sqlalchemy_has_what_the_driver_builds_on() -> None:
    """pyproject.toml's range of SQLAlchemy holds: a release in it that renamed one of the
    internals the driver fills or calls shows here by name."""
    assert sqlite_driver.missing_internals() == []


def test_an_sqlalchemy_without_an_internal_is_refused_naming_it_and_what_to_install() -> None:
    from sqlalchemy.dialects.sqlite.aiosqlite import AsyncAdapt_aiosqlite_cursor

    missing = sqlite_driver.missing_internals(
        [(AsyncAdapt_aiosqlite_cursor, "_rows"), (AsyncAdapt_aiosqlite_cursor, "_renamed")]
    )
    assert missing == ["AsyncAdapt_aiosqlite_cursor._renamed"]
    with pytest.raises(sqlite_driver.UnsupportedSQLAlchemy) as refused:
        sqlite_driver.check_sqlalchemy(missing)
    message = str(refused.value)
    assert "AsyncAdapt_aiosqlite_cursor._renamed" in message
    assert sqlalchemy.__version__ in message
    assert "sqlalchemy>=2.1.10,<2.2" in message


def test_a_pool_whose_own_settings_are_not_where_the_driver_reads_them_is_refused(
    monkeypatch: pytest.MonkeyPatch,
) -> None:
    monkeypatch.setattr(sqlite_driver, "POOL_BUILT_ON", ("_pre_ping", "_no_such_setting"))
    with pytest.raises(sqlite_driver.UnsupportedSQLAlchemy, match=r"Pool\._no_such_setting"):
        sqlite_driver.Pool(lambda: sqlite3.connect(":memory:"))
