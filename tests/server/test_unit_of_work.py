"""A `Database`'s unit of work (`Unit`): one connection, checked out by its first statement;
one database transaction on it, which the ORM's joins when the ORM is used; an ORM session
(`UnitSession`) made only then; reads below the ORM (`read_rows`) that make none and begin no
ORM transaction of their own."""

from __future__ import annotations

import pytest
from sqlalchemy import Connection, event, insert, literal_column, select, text
from sqlalchemy.exc import DBAPIError, IntegrityError, OperationalError, PendingRollbackError
from sqlalchemy.orm import Session
from sqlalchemy.pool import PoolProxiedConnection

from server.accounts.models import School
from server.core import sqlite_driver
from server.core.changes import Collected, begin_mark, note_write
from server.core.database import Database
from server.core.errors import NotFound
from server.core.unit_of_work import KeptGreenletSession, after_commit, read_rows, run_sync

SCHOOL_NAMES = select(School.name).order_by(School.name)


def checked_out(units_db: Database) -> int:
    return units_db.engine.sync_engine.pool.checkedout()  # type: ignore[attr-defined,no-any-return]


async def names(units_db: Database) -> list[str]:
    async with units_db.transaction() as session:
        return [row.name for row in await read_rows(session, SCHOOL_NAMES)]


async def test_a_unit_that_touches_nothing_checks_out_nothing(units_db: Database) -> None:
    async with units_db.transaction() as session:
        session.sync_session.info["asked"] = True
    assert checked_out(units_db) == 0
    with pytest.raises(NotFound):
        async with units_db.transaction():
            raise NotFound("nothing read")
    assert checked_out(units_db) == 0


async def test_a_read_below_the_orm_begins_no_orm_transaction(units_db: Database) -> None:
    async with units_db.transaction() as session:
        assert await read_rows(session, SCHOOL_NAMES) == []
        assert checked_out(units_db) == 1
        assert isinstance(session, KeptGreenletSession)
        assert session.orm_session() is None  # (the ORM's: never made, never begun)
        assert begin_mark(session.unit) is not None  # (the database's: begun)
    assert checked_out(units_db) == 0


async def test_a_read_then_an_orm_write_are_one_transaction_on_one_connection(
    units_db: Database,
) -> None:
    async with units_db.transaction() as session:
        await read_rows(session, SCHOOL_NAMES)
        read_on: Connection = await session.run_sync(Session.connection)
        session.add(School(name="North"))
        await session.flush()
        assert checked_out(units_db) == 1
        assert session.sync_session.get_transaction() is not None
        assert await session.run_sync(Session.connection) is read_on
        assert [row.name for row in await read_rows(session, SCHOOL_NAMES)] == ["North"]
        assert await names(units_db) == []  # (another unit: not committed yet)
    assert await names(units_db) == ["North"]
    assert checked_out(units_db) == 0


async def test_an_error_rolls_back_the_orms_writes_and_those_below_it(units_db: Database) -> None:
    def insert_below(sync: Session) -> None:
        sync.connection().execute(insert(School).values(name="Below"))
        note_write(sync, School.__table__)  # type: ignore[arg-type]

    with pytest.raises(NotFound):
        async with units_db.transaction() as session:
            await read_rows(session, SCHOOL_NAMES)
            await session.run_sync(insert_below)
            session.add(School(name="Orm"))
            await session.flush()
            raise NotFound("gone")
    assert await names(units_db) == []
    assert checked_out(units_db) == 0


async def test_a_write_below_the_orm_alone_is_committed(units_db: Database) -> None:
    def insert_below(sync: Session) -> None:
        sync.connection().execute(insert(School).values(name="Below"))
        note_write(sync, School.__table__)  # type: ignore[arg-type]

    async with units_db.transaction() as session:
        await session.run_sync(insert_below)
        assert session.sync_session.get_transaction() is None
    assert await names(units_db) == ["Below"]


async def test_the_mark_is_the_reads_and_the_orms_flush_is_told(units_db: Database) -> None:
    """The ORM's transaction, begun after a read, keeps the mark the read's began with (what
    the read saw may predate a commit in between), and what its flush wrote is told."""
    told: list[Collected] = []
    units_db.on_change(told.append)
    async with units_db.transaction() as session:
        await read_rows(session, SCHOOL_NAMES)
        began = begin_mark(session.sync_session)
        async with units_db.transaction() as other:
            other.add(School(name="Meanwhile"))
        session.add(School(name="Later"))
        await session.flush()
        assert begin_mark(session.sync_session) == began
        assert units_db.changes.changed_since({"schools"}, began or 0)
    assert [row.new and row.table for collected in told for row in collected.rows] == [
        "schools",
        "schools",
    ]


async def test_after_a_failed_flush_a_read_below_the_orm_fails_as_the_orm_does(
    units_db: Database,
) -> None:
    """Not a read in a fresh transaction that no longer holds the unit's writes."""
    async with units_db.transaction() as session:
        await read_rows(session, SCHOOL_NAMES)  # (kept: the next read is one SQLite does at once)
        session.add_all([School(name="West"), School(name="West")])  # (names are unique)
        with pytest.raises(IntegrityError):
            await session.flush()
        with pytest.raises(PendingRollbackError):
            await read_rows(session, SCHOOL_NAMES)
        with pytest.raises(PendingRollbackError):
            await session.run_sync(Session.connection)
    assert await names(units_db) == []


async def test_a_unit_that_only_reads_below_the_orm_makes_no_orm_session(
    units_db: Database,
) -> None:
    """Its reads (SQLAlchemy's way the first time, at once the next), its after-commit
    callbacks and its `info`: all the unit's own, with no `Session` made for them. A unit
    whose first read is one read at once holds the pool's connection alone, and gives it
    back to the pool for the next unit as it ends."""
    called: list[str] = []
    held: list[object] = []
    for _ in range(3):
        async with units_db.transaction() as session:
            assert isinstance(session, KeptGreenletSession)
            assert await read_rows(session, SCHOOL_NAMES) == []
            assert await read_rows(session, SCHOOL_NAMES) == []
            after_commit(session, lambda: called.append("committed"))
            session.info["asked"] = True
            assert session.orm_session() is None
            assert begin_mark(session.unit) is not None
            assert checked_out(units_db) == 1
            unit = session.unit
            pooled = unit.pooled if unit.connection is None else unit.connection.connection
            assert pooled is not None
            held.append(pooled.dbapi_connection)
        assert checked_out(units_db) == 0
    assert session.unit.pooled is None and session.unit.connection is None
    assert called == ["committed"] * 3
    assert held[0] is held[1] is held[2]  # (one connection, back in the pool each time)


async def test_an_orm_session_made_late_joins_the_units_connection_info_and_mark(
    units_db: Database,
) -> None:
    called: list[str] = []
    await names(units_db)  # (the statement kept: read at once, on the pool's connection)
    async with units_db.transaction() as session:
        assert isinstance(session, KeptGreenletSession)
        await read_rows(session, SCHOOL_NAMES)
        pooled = session.unit.pooled
        assert pooled is not None and session.unit.connection is None
        began = begin_mark(session.unit)
        after_commit(session, lambda: called.append("committed"))
        session.add(School(name="North"))  # (the ORM session, made here)
        orm = session.orm_session()
        assert orm is not None and orm.info is session.info
        await session.flush()
        read_on: Connection = await session.run_sync(Session.connection)
        assert read_on.connection is pooled and session.unit.pooled is None
        assert begin_mark(orm) == began
        assert [row.name for row in await read_rows(session, SCHOOL_NAMES)] == ["North"]
        assert checked_out(units_db) == 1
    assert called == ["committed"]
    assert await names(units_db) == ["North"]
    assert checked_out(units_db) == 0


async def test_an_error_in_a_unit_without_an_orm_session_rolls_it_back(
    units_db: Database,
) -> None:
    """A write below the ORM on the unit's connection (no `Session`), seen by its next read,
    then an error: rolled back, forgotten, and nothing told."""
    told: list[Collected] = []
    units_db.on_change(told.append)
    await names(units_db)
    with pytest.raises(NotFound):
        async with units_db.transaction() as session:
            assert isinstance(session, KeptGreenletSession)
            await read_rows(session, SCHOOL_NAMES)
            unit = session.unit
            await run_sync(lambda: unit.begun().execute(insert(School).values(name="Below")))
            note_write(unit, School.__table__)  # type: ignore[arg-type]
            assert [row.name for row in await read_rows(session, SCHOOL_NAMES)] == ["Below"]
            assert session.orm_session() is None
            raise NotFound("gone")
    assert await names(units_db) == []
    assert told == []
    assert checked_out(units_db) == 0


async def test_a_failed_read_below_the_orm_raises_sqlalchemys_error_and_ends_the_unit(
    units_db: Database,
) -> None:
    missing = select(literal_column("name")).select_from(text("no_such_table"))
    await names(units_db)
    with pytest.raises(OperationalError):
        async with units_db.transaction() as session:
            await read_rows(session, SCHOOL_NAMES)
            await read_rows(session, missing)
    assert checked_out(units_db) == 0
    assert await names(units_db) == []


# a read-only unit's connection, kept checked out by the pool for the next (`sqlite_driver.Pool`)


def pool_of(units_db: Database) -> sqlite_driver.Pool:
    pool = units_db.engine.sync_engine.pool
    assert isinstance(pool, sqlite_driver.Pool)
    return pool


def driver_of(pooled: PoolProxiedConnection) -> sqlite_driver.Connection:
    driver = sqlite_driver.inline_connection_of_pooled(pooled)
    assert driver is not None
    return driver


async def pooled_of_a_read(units_db: Database) -> PoolProxiedConnection:
    """The pool's connection a unit that only read (at once) held."""
    async with units_db.transaction() as session:
        await read_rows(session, SCHOOL_NAMES)
        pooled = session.unit.pooled
        assert pooled is not None and session.unit.connection is None
    return pooled


async def reads_at_once(units_db: Database, count: int) -> None:
    """`count` read-only units open at once, twice: the first time most make a connection
    (none is idle), the second time each reads at once, on one idle in the pool."""
    for _ in range(2):
        units = [units_db.transaction() for _ in range(count)]
        for unit in units:
            await read_rows(await unit.__aenter__(), SCHOOL_NAMES)
        assert checked_out(units_db) == count
        for unit in units:
            await unit.__aexit__(None, None, None)
        assert checked_out(units_db) == 0


async def test_a_read_only_units_connection_is_handed_to_the_next_as_it_was(
    units_db: Database,
) -> None:
    """Given back with nothing in it to reset, it stays checked out (no new checkout, no
    reset), idle as the pool counts it, and the next unit reads on it."""
    await names(units_db)  # (the statement kept: read at once, on the pool's connection)
    first = await pooled_of_a_read(units_db)
    its_driver = driver_of(first)
    assert not its_driver.in_transaction
    assert checked_out(units_db) == 0 and pool_of(units_db).checkedin() == 1
    assert await pooled_of_a_read(units_db) is first
    async with units_db.transaction() as session:
        session.add(School(name="North"))  # (a Connection on it: back to the queue after)
        await session.flush()
        assert session.unit.connection is not None
        assert session.unit.connection.connection is first
    after_a_write = await pooled_of_a_read(units_db)
    assert after_a_write is not first  # (checked out of the queue again)
    assert driver_of(after_a_write) is its_driver  # (the pool's one connection)
    assert not its_driver.in_transaction
    assert await names(units_db) == ["North"]


async def test_the_pool_keeps_no_connection_a_write_is_in(units_db: Database) -> None:
    pool = pool_of(units_db)
    pooled = await run_sync(pool.connect)
    driver = driver_of(pooled)
    await driver.execute("INSERT INTO schools (name, created_at) VALUES ('Half', '2026-01-01')")
    assert driver.in_transaction
    assert not pool.keep(pooled)
    pooled.close()  # (reset as it goes back: rolled back)
    assert not driver.in_transaction
    assert await names(units_db) == []


async def test_no_more_than_a_few_are_kept_and_the_pool_counts_them_idle(
    units_db: Database,
) -> None:
    await names(units_db)
    await reads_at_once(units_db, sqlite_driver.KEPT_CHECKED_OUT + 2)
    pool = pool_of(units_db)
    assert pool.checkedin() == sqlite_driver.KEPT_CHECKED_OUT + 2
    assert len(pool._kept) == sqlite_driver.KEPT_CHECKED_OUT
    assert f"Connections in pool: {sqlite_driver.KEPT_CHECKED_OUT + 2} " in pool.status()


async def test_a_disconnect_gives_the_kept_connections_back_to_be_replaced(
    units_db: Database,
) -> None:
    """A connection found closed under a statement invalidates the pool's connections: the
    kept ones go back to the queue, where each is replaced as it is next checked out."""
    await names(units_db)
    await reads_at_once(units_db, 2)
    kept = list(pool_of(units_db)._kept)
    assert len(kept) == 2
    async with units_db.engine.connect() as connection:  # (takes one of them)
        raw = await connection.get_raw_connection()
        (other,) = [pooled for pooled in kept if pooled is not raw]
        old = driver_of(other)
        driver_of(raw)._conn.close()
        with pytest.raises(DBAPIError) as failed:
            await connection.execute(text("SELECT 1"))
        assert failed.value.connection_invalidated
    assert pool_of(units_db)._kept == []
    for _ in range(2):  # (each connection replaced as it is checked out)
        assert await names(units_db) == []
    assert old._connection is None


async def test_dispose_closes_the_kept_connections(units_db: Database) -> None:
    await names(units_db)
    driver = driver_of(await pooled_of_a_read(units_db))
    await units_db.dispose()
    assert driver._connection is None


async def test_a_checkout_listener_added_later_is_called_at_every_checkout(
    units_db: Database,
) -> None:
    await names(units_db)
    kept = await pooled_of_a_read(units_db)
    checkouts: list[object] = []
    event.listen(units_db.engine.sync_engine.pool, "checkout", lambda *_: checkouts.append(1))
    again = await pooled_of_a_read(units_db)
    assert again is not kept and checkouts == [1]
    assert pool_of(units_db)._kept == []  # (none kept while it listens)
    await pooled_of_a_read(units_db)
    assert checkouts == [1, 1]
