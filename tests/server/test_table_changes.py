"""What `Database.transaction` records of the tables a unit of work changed, and when; and
the single flights that concurrent misses share."""

from __future__ import annotations

import asyncio

import pytest
from fastapi import FastAPI
from sqlalchemy import delete, select, update

from server.accounts.models import LoginFailure, School
from server.classes.models import SchoolClass
from server.core.changes import begin_mark
from server.core.database import Database
from server.core.errors import NotFound
from server.core.single_flight import SingleFlight


@pytest.fixture
def db(app: FastAPI) -> Database:
    database: Database = app.state.db
    return database


async def test_a_commit_records_what_it_flushed_and_what_the_database_cascades(
    db: Database,
) -> None:
    mark = db.changes.mark()
    async with db.transaction() as session:
        session.add(SchoolClass(school_id=1, name="Cascades"))
    assert db.changes.changed_since({"classes"}, mark)
    # class_members and mission_classes go with a class (ON DELETE CASCADE)
    assert db.changes.changed_since({"class_members"}, mark)
    assert db.changes.changed_since({"mission_classes"}, mark)
    assert not db.changes.changed_since({"rovers", "runs"}, mark)


async def test_statements_record_their_table(db: Database) -> None:
    mark = db.changes.mark()
    async with db.transaction() as session:
        await session.execute(update(School).where(School.id == 1).values(name="Renamed"))
    assert db.changes.changed_since({"schools"}, mark)
    mark = db.changes.mark()
    async with db.transaction() as session:
        await session.execute(delete(LoginFailure))
    assert db.changes.changed_since({"login_failures"}, mark)
    assert not db.changes.changed_since({"schools"}, mark)


async def test_reads_and_rollbacks_record_nothing(db: Database) -> None:
    mark = db.changes.mark()
    async with db.transaction() as session:
        await session.execute(select(School))
    with pytest.raises(NotFound):
        async with db.transaction() as session:
            session.add(SchoolClass(school_id=1, name="Rolled back"))
            await session.flush()
            raise NotFound("gone")
    assert db.changes.mark() == mark


async def test_the_mark_is_taken_when_the_transaction_begins(db: Database) -> None:
    async with db.transaction() as session:
        assert begin_mark(session.sync_session) is None
        await session.execute(select(School))
        began = begin_mark(session.sync_session)
        async with db.transaction() as other:
            other.add(SchoolClass(school_id=1, name="Meanwhile"))
        # the session's mark stays what it was: whatever it read may predate that commit
        assert begin_mark(session.sync_session) == began
        assert db.changes.changed_since({"classes"}, began or 0)


async def test_single_flight_shares_one_run_and_its_failure() -> None:
    flights: SingleFlight[int] = SingleFlight()
    runs = 0
    release = asyncio.Event()

    async def work() -> int:
        nonlocal runs
        runs += 1
        await release.wait()
        return 42

    waiting = [asyncio.create_task(flights.run("key", work)) for _ in range(5)]
    await asyncio.sleep(0)
    release.set()
    assert await asyncio.gather(*waiting) == [42] * 5
    assert runs == 1 and len(flights) == 0

    async def fail() -> int:
        raise ValueError("broken")

    failing = [asyncio.create_task(flights.run("key", fail)) for _ in range(3)]
    results = await asyncio.gather(*failing, return_exceptions=True)
    assert all(isinstance(result, ValueError) for result in results)
    # a later call runs afresh
    release.set()
    assert await flights.run("key", work) == 42 and runs == 2


async def test_a_cancelled_caller_cancels_neither_the_work_nor_the_others() -> None:
    flights: SingleFlight[str] = SingleFlight()
    release = asyncio.Event()

    async def work() -> str:
        await release.wait()
        return "done"

    leaver = asyncio.create_task(flights.run("key", work))
    stayer = asyncio.create_task(flights.run("key", work))
    await asyncio.sleep(0)
    leaver.cancel()
    await asyncio.sleep(0)
    release.set()
    assert await stayer == "done"
    assert leaver.cancelled()


async def test_closing_lets_short_runs_finish_and_cancels_the_rest() -> None:
    flights: SingleFlight[str] = SingleFlight()
    started = asyncio.Event()

    async def forever() -> str:
        started.set()
        await asyncio.Event().wait()
        return "never"

    async def short() -> str:
        await asyncio.sleep(0.01)
        return "done"

    stuck = flights.start("stuck", forever)
    finishing = flights.start("short", short)
    await started.wait()
    await flights.aclose(grace_s=2.0)  # long: a stalled machine must not cut the short one
    assert finishing.result() == "done"
    assert stuck.cancelled() and len(flights) == 0
