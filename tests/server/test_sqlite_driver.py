"""SQLite without a hand-off on every call (`server.core.sqlite_driver`): reads run on the
event loop, what may wait for a lock on the connection's thread, so a write held up by another
process never stalls the reads of everyone else; and it behaves as a database should."""

from __future__ import annotations

import asyncio
import sqlite3
import threading
from collections.abc import AsyncIterator
from pathlib import Path
from typing import Any

import pytest
from sqlalchemy import event, text
from sqlalchemy.exc import IntegrityError
from sqlalchemy.ext.asyncio import AsyncEngine

from server.core.database import make_engine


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
    await engine.dispose()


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


async def test_reads_run_on_the_loop_and_a_write_takes_its_lock_on_a_thread(
    engine: AsyncEngine,
) -> None:
    loop_thread = threading.get_ident()
    async with engine.begin() as conn:
        read_on = (await conn.execute(text("SELECT thread_of()"))).scalar_one()
        await conn.execute(text("INSERT INTO notes (body) VALUES (thread_of())"))
        written_on = (await conn.execute(text("SELECT body FROM notes"))).scalar_one()
    assert read_on == loop_thread, "a read was handed to a thread"
    assert int(written_on) != loop_thread, "a write waited for its lock on the event loop"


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
